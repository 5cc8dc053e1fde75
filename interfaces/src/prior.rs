//! The population prior file (`aware prior`): what the people a lab ran before turned
//! out to be, to the adaptive filter that followed each alone, so that a new person's prior is
//! fitted to them as well as to the people the stream brings. JSON, one object:
//!
//! ```json
//! { "format": "aware.prior.v1", "fitted_on": ["pilot.jsonl"],
//!   "people": [ { "participant": 1, "points": [ { "at": [0.5, …], "weight": 0.03 }, … ],
//!                 "memory": [ … ], "habits": [ … ], "choice": [ … ], "guesses": [ … ] }, … ] }
//! ```
//!
//! A filter config names the file (`prior = "recordings/prior.json"`); [`resolve`] reads it
//! into the config before a filter is built from it, so that every filter of a graph (the
//! belief process, the arbiter's, the launcher's offline check) starts from the same people.

use std::path::{Path, PathBuf};

use aware_core::belief::FilterConfig;
use aware_core::belief::adaptive::{DIMS, PersonPosterior};

/// The format this build writes and reads.
pub const FORMAT: &str = "aware.prior.v1";

/// The file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorFile {
    pub format: String,
    /// Where its people come from (the sessions it was fitted on).
    #[serde(default)]
    pub fitted_on: Vec<String>,
    pub people: Vec<PersonRecord>,
}

/// One person as the filter that followed them alone ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonRecord {
    /// Their id in the session they came from.
    pub participant: u32,
    pub points: Vec<PointRecord>,
    pub memory: Vec<f64>,
    #[serde(default)]
    pub habits: Vec<f64>,
    #[serde(default)]
    pub choice: Vec<f64>,
    #[serde(default)]
    pub guesses: Vec<f64>,
}

/// A profile's point in the unit cube of the profiles, and its posterior weight.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointRecord {
    pub at: Vec<f64>,
    pub weight: f64,
}

/// What is wrong with a prior file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error("cannot read the prior {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write the prior {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the prior {path} is not a prior file: {message}")]
    Parse { path: PathBuf, message: String },
    #[error(
        "the prior {path} is {found}; this build reads {FORMAT} (fit it again with `aware prior`)"
    )]
    Format { path: PathBuf, found: String },
    #[error("the prior {path}: person {index} (participant {participant}): {message}")]
    Person {
        path: PathBuf,
        index: usize,
        participant: u32,
        message: String,
    },
    #[error("the prior {path} has no people")]
    Empty { path: PathBuf },
}

impl PersonRecord {
    /// The record of `participant`'s posterior.
    pub fn of(participant: u32, p: &PersonPosterior) -> PersonRecord {
        PersonRecord {
            participant,
            points: p
                .points
                .iter()
                .map(|(at, weight)| PointRecord {
                    at: at.to_vec(),
                    weight: *weight,
                })
                .collect(),
            memory: p.memory.clone(),
            habits: p.habits.clone(),
            choice: p.choice.clone(),
            guesses: p.guesses.clone(),
        }
    }

    /// The posterior, if it is one this build's filter could have ended with.
    pub fn to_posterior(&self) -> Result<PersonPosterior, String> {
        let points = self
            .points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let at: [f64; DIMS] = p.at.as_slice().try_into().map_err(|_| {
                    format!(
                        "point {i} has {} coordinates; this build's profiles have {DIMS}",
                        p.at.len()
                    )
                })?;
                Ok((at, p.weight))
            })
            .collect::<Result<Vec<_>, String>>()?;
        let posterior = PersonPosterior {
            points,
            memory: self.memory.clone(),
            habits: self.habits.clone(),
            choice: self.choice.clone(),
            guesses: self.guesses.clone(),
        }
        .upgraded();
        posterior.check()?;
        Ok(posterior)
    }
}

/// Writes `people` (each with its participant id) to `path`, fitted on `fitted_on`.
pub fn write(
    path: &Path,
    people: &[(u32, PersonPosterior)],
    fitted_on: Vec<String>,
) -> Result<(), PriorError> {
    let file = PriorFile {
        format: FORMAT.to_string(),
        fitted_on,
        people: people
            .iter()
            .map(|(id, p)| PersonRecord::of(*id, p))
            .collect(),
    };
    let text = serde_json::to_string_pretty(&file).map_err(|e| PriorError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(path, text + "\n").map_err(|source| PriorError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the people of the prior at `path`, every one checked.
pub fn read(path: &Path) -> Result<Vec<PersonPosterior>, PriorError> {
    let owned = || path.to_path_buf();
    let text = std::fs::read_to_string(path).map_err(|source| PriorError::Read {
        path: owned(),
        source,
    })?;
    // The format first, so that another version is named as such rather than as a bad field.
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| PriorError::Parse {
        path: owned(),
        message: e.to_string(),
    })?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        found => {
            return Err(PriorError::Format {
                path: owned(),
                found: found.map_or("without a format".to_string(), |f| format!("format {f}")),
            });
        }
    }
    let file: PriorFile = serde_json::from_value(value).map_err(|e| PriorError::Parse {
        path: owned(),
        message: e.to_string(),
    })?;
    if file.people.is_empty() {
        return Err(PriorError::Empty { path: owned() });
    }
    file.people
        .iter()
        .enumerate()
        .map(|(index, p)| {
            p.to_posterior().map_err(|message| PriorError::Person {
                path: owned(),
                index,
                participant: p.participant,
                message,
            })
        })
        .collect()
}

/// Reads the prior `config` names, if any, into its [`FilterConfig::population`].
pub fn resolve(config: &mut FilterConfig) -> Result<(), PriorError> {
    config.population = match &config.prior {
        Some(path) => read(path)?,
        None => Vec::new(),
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use aware_core::belief::adaptive::{AdaptiveConfig, AdaptiveFilter};

    fn someone() -> PersonPosterior {
        AdaptiveFilter::new(AdaptiveConfig::default()).posterior_points()
    }

    #[test]
    fn a_prior_reads_back_as_written_and_a_config_naming_it_gets_its_people() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prior.json");
        let people = vec![(3, someone()), (5, someone())];
        write(&path, &people, vec!["pilot.jsonl".into()]).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back, vec![people[0].1.clone(), people[1].1.clone()]);
        let mut config = FilterConfig {
            prior: Some(path),
            ..FilterConfig::default()
        };
        resolve(&mut config).unwrap();
        assert_eq!(config.population.len(), 2);
    }

    #[test]
    fn a_bad_prior_is_refused_with_its_file_and_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prior.json");
        let good = serde_json::to_value(PriorFile {
            format: FORMAT.into(),
            fitted_on: Vec::new(),
            people: vec![PersonRecord::of(7, &someone())],
        })
        .unwrap();
        let cases: Vec<(String, &str)> = vec![
            ("{ not json".into(), "is not a prior file"),
            (
                good.to_string().replace(FORMAT, "aware.prior.v9"),
                "is format aware.prior.v9; this build reads aware.prior.v1",
            ),
            (
                good.to_string().replacen("\"weight\":", "\"wieght\":", 1),
                "unknown field `wieght`",
            ),
            (
                {
                    let mut v = good.clone();
                    v["people"][0]["points"][0]["at"] = serde_json::json!([0.5, 0.5]);
                    v.to_string()
                },
                "person 0 (participant 7): point 0 has 2 coordinates; this build's profiles have 12",
            ),
            (
                {
                    let mut v = good.clone();
                    v["people"][0]["points"][1]["at"][3] = serde_json::json!(1.5);
                    v.to_string()
                },
                "point 1: coordinate 1.5 is outside 0..=1",
            ),
            (
                {
                    let mut v = good.clone();
                    v["people"][0]["memory"] = serde_json::json!([1.0]);
                    v.to_string()
                },
                "memory has 1 weights",
            ),
            (
                {
                    let mut v = good.clone();
                    v["people"][0]["guesses"] = serde_json::json!([1.0, -1.0, 0.0]);
                    v.to_string()
                },
                "guesses: a count is not a finite number >= 0",
            ),
            (
                {
                    let mut v = good.clone();
                    v["people"] = serde_json::json!([]);
                    v.to_string()
                },
                "has no people",
            ),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, &text).unwrap();
            let err = read(&path).unwrap_err().to_string();
            assert!(err.contains(expected), "{err:?} should say {expected:?}");
            assert!(err.contains("prior.json"), "{err}");
        }
        let missing = read(&dir.path().join("none.json")).unwrap_err().to_string();
        assert!(missing.contains("cannot read the prior"), "{missing}");
    }
}
