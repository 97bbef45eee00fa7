//! Keys of the simulator's TOML inputs, and where they are written.
//!
//! A value out of its physical range is reported with its key ([`KeyPath`], e.g.
//! `scene.blocky.step_height` or `keyframes[3].truck_z`); [`line_of`] finds the line that writes
//! that key in the text of a file (from `toml`'s spans), so a binary can say `FILE:LINE: KEY: ...`
//! without this crate reading any file. [`locate`] does it over the layers a configuration is made
//! of (a file, the `[sim]` table of a scenario, `--set` overrides), latest first.

use std::fmt;

use toml::de::{DeTable, DeValue};

/// One step of a key path: a table key or an array index.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Segment {
    /// A key of a table.
    Key(String),
    /// An index into an array (0-based).
    Index(usize),
}

/// A path to a value in a TOML document, e.g. `scene.pile.height` or `keyframes[2].q1`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct KeyPath(pub Vec<Segment>);

impl KeyPath {
    /// The path of a dotted key (`"scene.roughness"`); `a.3.b` reads the 3 as an index.
    pub fn dotted(key: &str) -> Self {
        Self(
            key.split('.')
                .map(|s| match s.parse::<usize>() {
                    Ok(i) => Segment::Index(i),
                    Err(_) => Segment::Key(s.to_string()),
                })
                .collect(),
        )
    }

    /// This path followed by a key.
    pub fn key(&self, k: &str) -> Self {
        let mut p = self.clone();
        p.0.push(Segment::Key(k.to_string()));
        p
    }

    /// This path followed by an index.
    pub fn index(&self, i: usize) -> Self {
        let mut p = self.clone();
        p.0.push(Segment::Index(i));
        p
    }

    /// Whether `self` is `prefix` or lies under it.
    pub fn starts_with(&self, prefix: &KeyPath) -> bool {
        self.0.len() >= prefix.0.len() && self.0[..prefix.0.len()] == prefix.0[..]
    }

    /// Whether the path has no segment.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Segment::Key(k) => {
                    if i > 0 {
                        f.write_str(".")?;
                    }
                    let bare = !k.is_empty()
                        && k.chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
                    if bare {
                        f.write_str(k)?;
                    } else {
                        write!(f, "{k:?}")?;
                    }
                }
                Segment::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

/// Line (1-based) of `key` in the TOML `text`: the line of its key, or of the nearest enclosing
/// key or array element the text writes when the key itself is not written there (a keyframe's
/// field carried over from an earlier keyframe, a default). `None` when the text is not TOML or
/// writes none of the path.
pub fn line_of(text: &str, key: &KeyPath) -> Option<usize> {
    let root = DeTable::parse(text).ok()?;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&DeValue<'_>> = None;
    let mut best: Option<usize> = None;
    for seg in &key.0 {
        match seg {
            Segment::Key(k) => {
                let t = table.or_else(|| value.and_then(|v| v.as_table()))?;
                let Some((kk, v)) = t.iter().find(|(kk, _)| kk.get_ref().as_ref() == k.as_str())
                else {
                    break;
                };
                best = Some(kk.span().start);
                value = Some(v.get_ref());
                table = None;
            }
            Segment::Index(i) => {
                let Some(a) = value.and_then(|v| v.as_array()) else {
                    break;
                };
                let Some(item) = a.get(*i) else { break };
                let span = item.span();
                // An array of tables `[[x]]` gives its items the span of their contents; an inline
                // array gives the item itself. Either way its start is on the item's first line.
                best = Some(span.start);
                value = Some(item.get_ref());
                table = None;
            }
        }
    }
    best.map(|b| 1 + text[..b.min(text.len())].matches('\n').count())
}

/// One layer a configuration is built from, in the order they are applied.
#[derive(Clone, Copy, Debug)]
pub enum Layer<'a> {
    /// A whole file: its keys are the configuration's keys.
    File {
        /// File name for messages.
        name: &'a str,
        /// Its text.
        text: &'a str,
    },
    /// A table of overrides inside a file (a scenario's `[sim]`): each of its keys is a dotted
    /// configuration key (`"scene.roughness" = 0.1`).
    Overrides {
        /// File name for messages.
        name: &'a str,
        /// Its text.
        text: &'a str,
        /// Where the table is in that file (`sim`).
        table: &'a str,
    },
    /// `KEY=VALUE` overrides from a command line (`--set`) or a generator.
    Set {
        /// What set them (`--set`, `Monte Carlo run monte_carlo/017`).
        name: &'a str,
        /// The overrides.
        set: &'a [String],
    },
}

/// Where the configuration key `key` was last given a value: `FILE:LINE` or `--set KEY=VALUE`,
/// trying the layers from the last applied to the first. `None` when no layer writes it.
pub fn locate(key: &KeyPath, layers: &[Layer<'_>]) -> Option<String> {
    for layer in layers.iter().rev() {
        match *layer {
            Layer::Set { name, set } => {
                if let Some(s) = set.iter().rev().find(|s| {
                    let k = s.split_once('=').map_or(s.as_str(), |(k, _)| k).trim();
                    let p = KeyPath::dotted(k);
                    key.starts_with(&p) || p.starts_with(key)
                }) {
                    return Some(format!("{name} {s}"));
                }
            }
            Layer::Overrides { name, text, table } => {
                let Ok(root) = DeTable::parse(text) else {
                    continue;
                };
                let Some(t) = root
                    .get_ref()
                    .iter()
                    .find(|(k, _)| k.get_ref().as_ref() == table)
                    .and_then(|(_, v)| v.get_ref().as_table())
                else {
                    continue;
                };
                let hit = t.iter().find(|(k, _)| {
                    let p = KeyPath::dotted(k.get_ref());
                    key.starts_with(&p) || p.starts_with(key)
                });
                if let Some((k, _)) = hit {
                    let line = 1 + text[..k.span().start].matches('\n').count();
                    return Some(format!("{name}:{line}"));
                }
            }
            Layer::File { name, text } => {
                if let Some(line) = line_of(text, key) {
                    return Some(format!("{name}:{line}"));
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"# comment
name = "x"

[scene]
roughness = 0.05
pile = { x = 1.0, height = 2.0 }

[[keyframes]]
t = 0.0
q1 = 0.1

[[keyframes]]
t = 1.0
truck_z = -0.5

[sim]
"scene.roughness" = -0.1
"#;

    #[test]
    fn lines_of_keys_tables_and_array_items() {
        assert_eq!(line_of(TEXT, &KeyPath::dotted("name")), Some(2));
        assert_eq!(line_of(TEXT, &KeyPath::dotted("scene.roughness")), Some(5));
        assert_eq!(
            line_of(TEXT, &KeyPath::dotted("scene.pile.height")),
            Some(6)
        );
        let kf = KeyPath::default().key("keyframes");
        assert_eq!(line_of(TEXT, &kf.index(1).key("truck_z")), Some(14));
        assert_eq!(line_of(TEXT, &kf.index(0).key("q1")), Some(10));
        // A key not written falls back to the nearest written ancestor.
        let l = line_of(TEXT, &kf.index(1).key("q1")).unwrap();
        assert!((12..=14).contains(&l), "{l}");
        assert_eq!(
            line_of(TEXT, &KeyPath::dotted("scene.floor_roughness")),
            Some(4)
        );
        assert_eq!(line_of(TEXT, &KeyPath::dotted("nothing.here")), None);
        assert_eq!(line_of("not = [toml", &KeyPath::dotted("not")), None);
    }

    #[test]
    fn the_last_layer_that_writes_a_key_is_named() {
        let set = vec!["lidar.dropout=0.5".to_string()];
        let layers = [
            Layer::File {
                name: "sim.toml",
                text: TEXT,
            },
            Layer::Overrides {
                name: "s.toml",
                text: TEXT,
                table: "sim",
            },
            Layer::Set {
                name: "--set",
                set: &set,
            },
        ];
        let at = |k: &str| locate(&KeyPath::dotted(k), &layers);
        assert_eq!(at("scene.roughness").as_deref(), Some("s.toml:17"));
        assert_eq!(
            at("lidar.dropout").as_deref(),
            Some("--set lidar.dropout=0.5")
        );
        assert_eq!(at("scene.pile.x").as_deref(), Some("sim.toml:6"));
        assert_eq!(at("inclinometers.boom"), None);
    }

    #[test]
    fn display_quotes_keys_that_need_it() {
        let p = KeyPath::default()
            .key("sim")
            .key("scene.roughness")
            .key("keyframes")
            .index(2);
        assert_eq!(p.to_string(), "sim.\"scene.roughness\".keyframes[2]");
        assert_eq!(
            KeyPath::dotted("lidars.1.position").to_string(),
            "lidars[1].position"
        );
    }
}
