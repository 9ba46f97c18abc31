//! Field-by-field validation with dotted field paths in the errors.

use crate::ConfigError;
use crate::ranges::{Number, Range};

/// Something that can check its own values. `path` is the dotted prefix of its fields
/// (e.g. `vehicle`), so errors read `vehicle.mass_kg must be > 0`.
pub trait Validate {
    fn validate(&self, check: &mut Check) -> Result<(), ConfigError>;
}

/// Collects the origin (file or built-in name) and the current field path while validating.
pub struct Check {
    origin: String,
    path: Vec<&'static str>,
}

impl Check {
    pub fn new(origin: impl Into<String>) -> Self {
        Check {
            origin: origin.into(),
            path: Vec::new(),
        }
    }

    /// Validates `inner` with `section` appended to the field path.
    pub fn section<T: Validate + ?Sized>(
        &mut self,
        section: &'static str,
        inner: &T,
    ) -> Result<(), ConfigError> {
        self.path.push(section);
        let result = inner.validate(self);
        self.path.pop();
        result
    }

    /// The error for `field` under the current path.
    pub fn invalid(&self, field: &str, reason: impl Into<String>) -> ConfigError {
        let mut full = self.path.join(".");
        if !full.is_empty() {
            full.push('.');
        }
        full.push_str(field);
        ConfigError::Invalid {
            origin: self.origin.clone(),
            field: full,
            reason: reason.into(),
        }
    }

    pub fn finite(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(field, format!("must be finite, got {value}")))
        }
    }

    pub fn positive(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.finite(field, value)?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("must be > 0, got {value}")))
        }
    }

    pub fn non_negative(&self, field: &str, value: f64) -> Result<(), ConfigError> {
        self.finite(field, value)?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(field, format!("must be >= 0, got {value}")))
        }
    }

    pub fn in_range(
        &self,
        field: &str,
        value: f64,
        low: f64,
        high: f64,
    ) -> Result<(), ConfigError> {
        self.finite(field, value)?;
        if (low..=high).contains(&value) {
            Ok(())
        } else {
            Err(self.invalid(
                field,
                format!("must be within [{low}, {high}], got {value}"),
            ))
        }
    }

    /// `value` is finite and within `range` (one of the constants of [`crate::ranges`]).
    pub fn within(&self, field: &str, value: f64, range: Range) -> Result<(), ConfigError> {
        self.finite(field, value)?;
        if range.contains(value) {
            Ok(())
        } else {
            Err(self.invalid(
                field,
                format!("must be within {range}, got {}", Number(value)),
            ))
        }
    }

    /// [`Check::within`] for each element, naming the element as `field[i]`.
    pub fn each_within<const N: usize>(
        &self,
        field: &str,
        values: &[f64; N],
        range: Range,
    ) -> Result<(), ConfigError> {
        self.each(field, values, |c, f, v| c.within(f, v, range))
    }

    /// Applies `rule` to each element, naming the element as `field[i]`.
    pub fn each<const N: usize>(
        &self,
        field: &str,
        values: &[f64; N],
        rule: impl Fn(&Self, &str, f64) -> Result<(), ConfigError>,
    ) -> Result<(), ConfigError> {
        values
            .iter()
            .enumerate()
            .try_for_each(|(i, &v)| rule(self, &format!("{field}[{i}]"), v))
    }
}

/// Reads a configuration file (scenario, distribution, gains). Only a regular file: opening a FIFO
/// would block the launch before anything could interrupt it, and a device or a directory holds
/// no configuration; and at most [`CONFIG_FILE_BYTES`](crate::ranges::CONFIG_FILE_BYTES).
pub fn read_config_file(path: &std::path::Path) -> Result<String, ConfigError> {
    let io = |source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    };
    let not_regular = || {
        io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ))
    };
    if !std::fs::metadata(path).map_err(io)?.is_file() {
        return Err(not_regular());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    if !file.metadata().map_err(io)?.is_file() {
        return Err(not_regular());
    }
    // The size is judged on what is read, not on what the metadata said: the file may grow in
    // between, and some files (in /proc) say 0.
    let limit = crate::ranges::CONFIG_FILE_BYTES;
    let mut text = String::new();
    std::io::Read::read_to_string(&mut std::io::Read::take(file, limit + 1), &mut text)
        .map_err(io)?;
    if text.len() as u64 > limit {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("more than the {limit} bytes a configuration file may have"),
        )));
    }
    Ok(text)
}

/// Parses TOML into `T` and validates it; parse errors keep the parser's message, which names the
/// unknown, missing or mistyped field and its line.
pub fn parse_validated<T>(text: &str, origin: &str) -> Result<T, ConfigError>
where
    T: serde::de::DeserializeOwned + Validate,
{
    let value: T = toml::from_str(text).map_err(|e| ConfigError::Parse {
        origin: origin.to_string(),
        message: e.to_string().trim_end().to_string(),
    })?;
    value.validate(&mut Check::new(origin))?;
    Ok(value)
}
