"""Output for the eye: figures of recorded runs (:mod:`~encircle.visual.plotting`), frames of a
live environment (:mod:`~encircle.visual.render`), videos (:mod:`~encircle.visual.video`) and
recorded environment episodes (:mod:`~encircle.visual.recording`)."""
