//! Which images a render writes per frame (`homer render --outputs rgb,depth`): the colour
//! frames, the depth maps (`render::depth`), or both. A small closed set parsed here, so every
//! caller refuses an unknown name with the same message listing the known ones.

use std::fmt;
use std::str::FromStr;

/// The outputs of a render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outputs {
    /// `<stem>.png` colour frames.
    pub rgb: bool,
    /// `depth/<stem>.png` 16-bit depth and `depth/preview/<stem>.png`.
    pub depth: bool,
}

/// The names `--outputs` knows, in the order they are listed.
pub const NAMES: [&str; 2] = ["rgb", "depth"];

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OutputsError {
    #[error("unknown output {name:?} (known: {})", NAMES.join(", "))]
    Unknown { name: String },
    #[error("no output named (give one or more of {}, comma-separated)", NAMES.join(", "))]
    Empty,
}

impl Outputs {
    /// Colour frames only: what a render writes unless asked otherwise.
    pub const RGB: Self = Self {
        rgb: true,
        depth: false,
    };
    /// Depth maps only.
    pub const DEPTH: Self = Self {
        rgb: false,
        depth: true,
    };
}

impl Default for Outputs {
    fn default() -> Self {
        Self::RGB
    }
}

impl FromStr for Outputs {
    type Err = OutputsError;

    /// A comma-separated list of [`NAMES`] (spaces around names allowed, repeats harmless).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut out = Self {
            rgb: false,
            depth: false,
        };
        for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match name {
                "rgb" => out.rgb = true,
                "depth" => out.depth = true,
                _ => {
                    return Err(OutputsError::Unknown {
                        name: name.to_string(),
                    });
                }
            }
        }
        if !out.rgb && !out.depth {
            return Err(OutputsError::Empty);
        }
        Ok(out)
    }
}

impl fmt::Display for Outputs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = [(self.rgb, "rgb"), (self.depth, "depth")]
            .into_iter()
            .filter_map(|(on, n)| on.then_some(n))
            .collect();
        f.write_str(&names.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_parse_and_unknown_names_are_refused_by_name() {
        assert_eq!("rgb".parse(), Ok(Outputs::RGB));
        assert_eq!("depth".parse(), Ok(Outputs::DEPTH));
        let both: Outputs = " depth , rgb,rgb".parse().unwrap();
        assert!(both.rgb && both.depth);
        assert_eq!(both.to_string(), "rgb,depth");
        let err = "rgb,normals".parse::<Outputs>().unwrap_err().to_string();
        assert!(
            err.contains("\"normals\"") && err.contains("rgb, depth"),
            "{err}"
        );
        assert_eq!(",".parse::<Outputs>(), Err(OutputsError::Empty));
    }
}
