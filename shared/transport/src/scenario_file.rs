//! Reading a scenario from a file: the size-limited regular-file reader of
//! [`crate::textfile`], then the math crate's parser (which sees only text).

use flock::scenario::{Scenario, ScenarioError};
use std::path::Path;

/// Reads, parses and validates the scenario file `path`.
pub fn load_scenario(path: &Path) -> Result<Scenario, ScenarioError> {
    let text =
        crate::textfile::read_regular(path, crate::textfile::MAX_INPUT_BYTES).map_err(|err| {
            ScenarioError::Io {
                path: path.to_owned(),
                err,
            }
        })?;
    Scenario::from_str(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name)
    }

    #[test]
    fn a_file_loads_as_its_text_parses() {
        let p = shipped("thesis-ch5.toml");
        let text = std::fs::read_to_string(&p).unwrap();
        let from_text = Scenario::from_str(&text, &p).unwrap();
        let loaded = load_scenario(&p).unwrap();
        assert_eq!(loaded.name, from_text.name);
        assert_eq!(loaded.ids, from_text.ids);
        assert_eq!(loaded.initial, from_text.initial);
        assert_eq!(loaded.law, from_text.law);
    }

    #[test]
    fn a_missing_file_or_a_folder_is_an_io_error_naming_the_path() {
        for p in [shipped("no-such-scenario.toml"), shipped("")] {
            match load_scenario(&p) {
                Err(e @ ScenarioError::Io { .. }) => {
                    assert!(e.to_string().contains(&p.display().to_string()), "{e}")
                }
                other => panic!("{}: {other:?}", p.display()),
            }
        }
    }
}
