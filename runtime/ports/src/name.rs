//! Port names in the YARP style: `/lookaround/rgbd:i`, `/lookaround/goal:o`.

use std::fmt;

/// Whether a port is read (`:i`) or written (`:o`) by the process that owns it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    Input,
    Output,
}

/// A validated port name: `/` then one or more `/`-separated segments of `[A-Za-z0-9_.-]`, then `:i` or `:o`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PortName(String);

/// Why a string is not a port name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad port name {name:?}: {why} (expected e.g. \"/lookaround/rgbd:i\" or \"/lookaround/goal:o\")")]
pub struct PortNameError {
    pub name: String,
    pub why: &'static str,
}

impl PortName {
    /// Longest accepted name, in bytes; keeps names usable as iceoryx2 service names and in logs.
    pub const MAX_LEN: usize = 127;

    pub fn parse(name: &str) -> Result<Self, PortNameError> {
        let fail = |why| {
            Err(PortNameError {
                name: name.to_owned(),
                why,
            })
        };
        if name.len() > Self::MAX_LEN {
            return fail("longer than 127 bytes");
        }
        let Some(path) = name.strip_prefix('/') else {
            return fail("must start with '/'");
        };
        let Some((path, suffix)) = path.rsplit_once(':') else {
            return fail("must end with ':i' or ':o'");
        };
        if suffix != "i" && suffix != "o" {
            return fail("must end with ':i' or ':o'");
        }
        if path.is_empty() || path.split('/').any(str::is_empty) {
            return fail("empty path segment");
        }
        let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/');
        if !path.chars().all(allowed) {
            return fail("segments may contain only ASCII letters, digits, '_', '-' and '.'");
        }
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    pub fn direction(&self) -> Direction {
        if self.0.ends_with(":i") {
            Direction::Input
        } else {
            Direction::Output
        }
    }
}

impl fmt::Display for PortName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for PortName {
    type Err = PortNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_yarp_style_names() {
        let p = PortName::parse("/lookaround/rgbd:i").expect("valid");
        assert_eq!(p.direction(), Direction::Input);
        assert_eq!(
            PortName::parse("/a/b-c/d_e.f:o").map(|p| p.direction()),
            Ok(Direction::Output)
        );
    }

    #[test]
    fn rejects_malformed_names_with_a_reason() {
        for bad in [
            "lookaround/rgbd:i",
            "/lookaround/rgbd",
            "/lookaround/rgbd:x",
            "//x:i",
            "/a b:i",
            "/:i",
        ] {
            let err = PortName::parse(bad).expect_err(bad);
            assert_eq!(err.name, bad);
            assert!(err.to_string().contains("expected"), "{err}");
        }
        assert!(PortName::parse(&format!("/{}:i", "a".repeat(200))).is_err());
    }
}
