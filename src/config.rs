//! Run configuration: one TOML document with a section per stage, loaded from `--config FILE`
//! and overridden field by field from the command line with `--set section.field=value`.
//!
//! The merge works on TOML values (defaults ← file ← overrides) before deserialising, so every
//! field of every section is overridable without a flag written for it, and unknown keys are
//! rejected with the key's name instead of being ignored.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// The whole configuration. Each stage owns its section's type.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub synth: crate::synth::SynthConfig,
    pub inpaint: crate::inpaint::InpaintConfig,
    pub homm: crate::homm::HommConfig,
    pub gs: crate::train::gs::GsConfig,
    pub points: crate::points::PointsConfig,
    pub eval: crate::eval::EvalConfig,
    pub nerf: crate::field::nerf::NerfConfig,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config {path} is not valid TOML: {source}")]
    Parse {
        path: PathBuf,
        source: Box<toml::de::Error>,
    },
    #[error("override `{0}` must look like section.field=value")]
    OverrideSyntax(String),
    #[error("override `{key}`: `{prefix}` is not a table")]
    OverrideNotTable { key: String, prefix: String },
    #[error("invalid configuration ({origin}): {message}")]
    Invalid { origin: String, message: String },
}

/// Loads `T` from its defaults, then the file (if any), then `key=value` overrides.
pub fn load<T: Serialize + DeserializeOwned + Default>(
    file: Option<&Path>,
    overrides: &[String],
) -> Result<T, ConfigError> {
    load_with_preset(None, file, overrides)
}

/// A named TOML preset built into the binary (e.g. the demo's), applied over the defaults and
/// under the file and the overrides.
#[derive(Clone, Copy, Debug)]
pub struct Preset<'a> {
    pub name: &'a str,
    pub toml: &'a str,
}

/// Like [`load`], with `preset` layered between the defaults and the file.
pub fn load_with_preset<T: Serialize + DeserializeOwned + Default>(
    preset: Option<Preset<'_>>,
    file: Option<&Path>,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let text = match file {
        Some(path) => Some(
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.to_path_buf(),
                source,
            })?,
        ),
        None => None,
    };
    layered(preset, file.zip(text.as_deref()), overrides)
}

/// Like [`load`] with the file's text already read (`path` names it in errors).
pub fn from_text<T: Serialize + DeserializeOwned + Default>(
    path: &Path,
    text: &str,
    overrides: &[String],
) -> Result<T, ConfigError> {
    layered(None, Some((path, text)), overrides)
}

fn layered<T: Serialize + DeserializeOwned + Default>(
    preset: Option<Preset<'_>>,
    file: Option<(&Path, &str)>,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let mut value = toml::Value::try_from(T::default()).map_err(|e| ConfigError::Invalid {
        origin: "defaults".into(),
        message: e.to_string(),
    })?;
    let mut origin = "defaults".to_string();
    if let Some(preset) = preset {
        let preset_value: toml::Value =
            toml::from_str(preset.toml).map_err(|source| ConfigError::Parse {
                path: PathBuf::from(preset.name),
                source: Box::new(source),
            })?;
        merge(&mut value, preset_value);
        origin = format!("preset {}", preset.name);
    }
    if let Some((path, text)) = file {
        let file_value: toml::Value =
            toml::from_str(text).map_err(|source| ConfigError::Parse {
                path: path.to_path_buf(),
                source: Box::new(source),
            })?;
        merge(&mut value, file_value);
        origin = path.display().to_string();
    }
    for item in overrides {
        apply_override(&mut value, item)?;
    }
    if !overrides.is_empty() {
        origin.push_str(" + command-line overrides");
    }
    value
        .try_into()
        .map_err(|e: toml::de::Error| ConfigError::Invalid {
            origin,
            message: e.message().to_string(),
        })
}

/// Recursively overlays `top` onto `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut toml::Value, top: toml::Value) {
    match (base, top) {
        (toml::Value::Table(b), toml::Value::Table(t)) => {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(existing) => merge(existing, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, t) => *b = t,
    }
}

/// Applies `a.b.c=value`, where value is read as a TOML literal (number, bool, array, quoted
/// string) and falls back to a bare string.
fn apply_override(root: &mut toml::Value, item: &str) -> Result<(), ConfigError> {
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| ConfigError::OverrideSyntax(item.to_string()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(ConfigError::OverrideSyntax(item.to_string()));
    }
    let parsed = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = root;
    for (i, part) in parts.iter().enumerate() {
        let table = node
            .as_table_mut()
            .ok_or_else(|| ConfigError::OverrideNotTable {
                key: key.to_string(),
                prefix: parts[..i].join("."),
            })?;
        if i + 1 == parts.len() {
            table.insert(part.to_string(), parsed);
            return Ok(());
        }
        node = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Section {
        steps: u32,
        rate: f64,
        name: String,
    }
    impl Default for Section {
        fn default() -> Self {
            Self {
                steps: 10,
                rate: 0.5,
                name: "a".into(),
            }
        }
    }
    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Root {
        train: Section,
    }

    #[test]
    fn file_then_overrides_take_precedence() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "[train]\nsteps = 20\nname = \"file\"\n").unwrap();
        let cfg: Root = load(
            Some(&p),
            &["train.rate=0.25".into(), "train.name=cli".into()],
        )
        .unwrap();
        assert_eq!(
            cfg.train,
            Section {
                steps: 20,
                rate: 0.25,
                name: "cli".into()
            }
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = load::<Root>(None, &["train.stepz=3".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("stepz"), "{err}");
        let err = load::<Root>(None, &["train.steps=fast".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("invalid"), "{err}");
        assert!(load::<Root>(None, &["nonsense".into()]).is_err());
    }

    /// `configs/default.toml` says it holds the built-in defaults: for the trainers' mask
    /// losses it must (a preset that silently switched the loss would change every run).
    #[test]
    fn the_default_preset_spells_out_the_mask_losses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/default.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("[gs.mask_lpips]") && text.contains("[nerf.mask_lpips]"));
        let preset: Config = load(Some(&path), &[]).unwrap();
        let built_in = Config::default();
        assert_eq!(preset.gs.mask_loss, built_in.gs.mask_loss);
        assert_eq!(preset.gs.mask_lpips, built_in.gs.mask_lpips);
        assert_eq!(preset.nerf.mask_loss, built_in.nerf.mask_loss);
        assert_eq!(preset.nerf.mask_lpips, built_in.nerf.mask_lpips);
        assert_eq!(preset.nerf.mask_lpips_every, built_in.nerf.mask_lpips_every);
        let set: Config = load(
            Some(&path),
            &[
                "gs.mask_loss=l1+lpips".into(),
                "gs.mask_lpips.weight=0.3".into(),
            ],
        )
        .unwrap();
        assert_eq!(set.gs.mask_loss, crate::eval::lpips_loss::MaskLoss::L1Lpips);
        assert_eq!(set.gs.mask_lpips.weight, 0.3);
    }

    #[test]
    fn shipped_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                load::<Config>(Some(&path), &[]).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 1, "configs/ holds at least one preset");
    }
}
