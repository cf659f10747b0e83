//! Choice enums: a setting that takes one of a few names, each name stated once.
//!
//! [`choice_enum!`] declares the enum with one `Variant = "name"` line per choice and derives
//! from that list `NAMES` (in the order of the variants), `parse` (whose error names the
//! setting, the value and every allowed name), `name`, and serde as the name, so that a
//! configuration file, the binding and `EnvConfig.fields()` all read the one list.

/// Declares a choice enum; see the module docs. `$what` is the setting named in errors.
macro_rules! choice_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident as $what:literal {
            $( $(#[$vmeta:meta])* $variant:ident = $text:literal, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name {
            $( $(#[$vmeta])* $variant, )+
        }

        impl $name {
            /// Accepted names, in the order of the variants.
            pub const NAMES: [&'static str; [$($text),+].len()] = [$($text),+];
            /// Every variant, in the order of [`Self::NAMES`].
            pub const ALL: [Self; [$($text),+].len()] = [$(Self::$variant),+];

            /// Parses one of [`Self::NAMES`]; the error lists them.
            pub fn parse(name: &str) -> $crate::error::Result<Self> {
                match Self::NAMES.iter().position(|n| *n == name) {
                    Some(i) => Ok(Self::ALL[i]),
                    None => Err($crate::error::EncircleError::UnknownOption {
                        what: $what.into(),
                        value: name.into(),
                        allowed: Self::NAMES.join(", "),
                    }),
                }
            }

            /// The name [`Self::parse`] reads back.
            pub fn name(self) -> &'static str {
                Self::NAMES[self as usize]
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, ser: S) -> ::std::result::Result<S::Ok, S::Error> {
                ser.serialize_str(self.name())
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(de: D) -> ::std::result::Result<Self, D::Error> {
                let text = <std::borrow::Cow<'de, str>>::deserialize(de)?;
                Self::parse(&text).map_err(<D::Error as serde::de::Error>::custom)
            }
        }
    };
}

pub(crate) use choice_enum;

#[cfg(test)]
mod tests {
    choice_enum! {
        /// A test choice.
        #[derive(Default)]
        enum Pick as "pick" {
            #[default]
            One = "one",
            Two = "two-words",
        }
    }

    #[test]
    fn names_parse_and_serde_agree() {
        assert_eq!(Pick::NAMES, ["one", "two-words"]);
        assert_eq!(Pick::default(), Pick::One);
        for pick in Pick::ALL {
            assert_eq!(Pick::parse(pick.name()).unwrap(), pick);
        }
        #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
        struct Holder {
            pick: Pick,
        }
        let text = toml::to_string(&Holder { pick: Pick::Two }).unwrap();
        assert_eq!(text.trim(), "pick = \"two-words\"");
        assert_eq!(
            toml::from_str::<Holder>(&text).unwrap(),
            Holder { pick: Pick::Two }
        );
        let err = Pick::parse("three").unwrap_err().to_string();
        assert!(
            err.contains("pick") && err.contains("one, two-words"),
            "{err}"
        );
        assert!(toml::from_str::<Holder>("pick = \"three\"").is_err());
    }
}
