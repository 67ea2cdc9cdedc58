//! `config/lookaround.toml` written from the code: every key at its default, under the doc comment of the
//! field it sets.
//!
//! The texts come from the config structs' doc comments (through their JSON schema, `schemars`), the
//! values from [`Config::default`], so the file cannot drift from either; a test holds the shipped file
//! equal to [`documented_defaults`]. Layout rules: a top-level section opens with a rule line; a field's
//! doc is its comment, verbatim but for code fences; a table of a tagged enum (a port binding) shows its
//! values only; an optional table left out by default (`[queue]`) is shown commented out with its own
//! defaults, each key line as `#key = value` so that removing the first `#` of those lines enables it.

use anyhow::{Context as _, bail};
use serde_json::Value as Json;

use crate::config_file::Config;

/// The shipped configuration file's text.
pub fn documented_defaults() -> anyhow::Result<String> {
    let schema = schemars::schema_for!(Config);
    let root = schema.as_value();
    let values = toml::Value::try_from(Config::default()).context("the defaults do not serialise")?;
    let mut out = Out::default();
    out.comment(describe(root));
    let defs = root.get("$defs").unwrap_or(&Json::Null);
    let writer = Writer { defs };
    writer.table(&mut out, &[], root, values.as_table(), false)?;
    Ok(out.text)
}

const RULE: &str = "# ---------------------------------------------------------------------------------------------------------";

#[derive(Default)]
struct Out {
    text: String,
}

impl Out {
    /// A doc text as comment lines, without the fences that make it a code block in rustdoc.
    fn comment(&mut self, text: &str) {
        for line in text.lines().filter(|l| !l.starts_with("```")) {
            let line = format!("# {line}");
            self.text.push_str(line.trim_end());
            self.text.push('\n');
        }
    }

    fn line(&mut self, line: &str) {
        self.text.push_str(line);
        self.text.push('\n');
    }
}

struct Writer<'a> {
    defs: &'a Json,
}

impl Writer<'_> {
    /// The definition a property's schema refers to (through `$ref`, or the first `$ref` of an `anyOf`
    /// for an `Option`), else the schema itself.
    fn resolve<'s>(&'s self, schema: &'s Json) -> &'s Json {
        let reference = schema.get("$ref").or_else(|| {
            schema
                .get("anyOf")?
                .as_array()?
                .iter()
                .find_map(|s| s.get("$ref"))
        });
        match reference
            .and_then(Json::as_str)
            .and_then(|r| r.strip_prefix("#/$defs/"))
        {
            Some(name) => self.defs.get(name).unwrap_or(schema),
            None => schema,
        }
    }

    /// One table: its scalar keys, then its subtables, in the struct's field order. `values` is `None`
    /// for a table absent by default (then its schema's own defaults are shown, commented out).
    fn table(
        &self,
        out: &mut Out,
        path: &[&str],
        schema: &Json,
        values: Option<&toml::Table>,
        commented: bool,
    ) -> anyhow::Result<()> {
        let prefix = if commented { "#" } else { "" };
        let defaults;
        let values = match values {
            Some(v) => v,
            None => {
                defaults = schema_defaults(schema).with_context(|| format!("[{}]", path.join(".")))?;
                &defaults
            }
        };
        let properties = schema.get("properties").and_then(Json::as_object);
        let mut keys: Vec<(&str, Option<&Json>)> = match properties {
            Some(p) => p.iter().map(|(k, s)| (k.as_str(), Some(s))).collect(),
            // A tagged enum (one of several structs): the values' own order, tag first.
            None => values.keys().map(|k| (k.as_str(), None)).collect(),
        };
        let is_table = |key: &str, s: Option<&Json>| match values.get(key) {
            Some(v) => v.is_table(),
            None => s.is_some_and(|s| self.resolve(s).get("properties").is_some()),
        };
        keys.sort_by_key(|&(k, s)| is_table(k, s)); // stable: field order within scalars and within tables
        let scalars = keys.iter().filter(|&&(k, s)| !is_table(k, s)).count();
        if scalars > 0 && !path.is_empty() {
            out.line(&format!("{prefix}[{}]", path.join(".")));
        }
        for &(key, schema) in &keys {
            let description = schema.map(describe).unwrap_or("");
            let mut sub: Vec<&str> = path.to_vec();
            sub.push(key);
            if is_table(key, schema) {
                let Some(schema) = schema else {
                    bail!("[{}] is a table inside a tagged enum", sub.join("."));
                };
                let value = values.get(key);
                out.line("");
                if path.is_empty() {
                    out.line(RULE);
                }
                out.comment(description);
                let commented = commented || value.is_none();
                self.table(
                    out,
                    &sub,
                    self.resolve(schema),
                    value.and_then(toml::Value::as_table),
                    commented,
                )?;
            } else {
                out.comment(description);
                match values.get(key) {
                    Some(value) => out.line(&format!("{prefix}{key} = {}", render(value))),
                    None => {
                        let example = schema
                            .and_then(|s| s.get("examples")?.as_array()?.first())
                            .with_context(|| {
                                format!("{} has no default and no #[schemars(example)]", sub.join("."))
                            })?;
                        out.line(&format!("# {key} = {}", render(&json_to_toml(example)?)));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The text of a property or definition: its doc comment.
fn describe(schema: &Json) -> &str {
    schema.get("description").and_then(Json::as_str).unwrap_or("")
}

/// A struct's field defaults as its schema states them (`#[serde(default)]` on the struct).
fn schema_defaults(schema: &Json) -> anyhow::Result<toml::Table> {
    let Some(properties) = schema.get("properties").and_then(Json::as_object) else {
        bail!("not a struct");
    };
    let mut table = toml::Table::new();
    for (key, property) in properties {
        let default = property
            .get("default")
            .with_context(|| format!("{key} has no default"))?;
        table.insert(key.clone(), json_to_toml(default)?);
    }
    Ok(table)
}

fn json_to_toml(value: &Json) -> anyhow::Result<toml::Value> {
    toml::Value::try_from(value).with_context(|| format!("{value} has no TOML form"))
}

/// A value as TOML writes it, with large integers grouped in thousands (`67_108_864`).
fn render(value: &toml::Value) -> String {
    match value {
        toml::Value::Integer(i) if i.unsigned_abs() >= 100_000 => {
            let digits = i.unsigned_abs().to_string();
            let mut grouped = String::new();
            for (n, c) in digits.chars().enumerate() {
                if n > 0 && (digits.len() - n) % 3 == 0 {
                    grouped.push('_');
                }
                grouped.push(c);
            }
            if *i < 0 { format!("-{grouped}") } else { grouped }
        }
        toml::Value::Array(items) => {
            let items: Vec<String> = items.iter().map(render).collect();
            format!("[{}]", items.join(", "))
        }
        // An `f32` field reaches TOML widened to `f64` (0.3 as 0.30000001192092896): write the shortest
        // text that reads back as the same `f32`.
        toml::Value::Float(f) if f.is_finite() && f64::from(*f as f32) == *f => {
            let short = (*f as f32).to_string();
            if short.contains(['.', 'e']) {
                short
            } else {
                format!("{short}.0")
            }
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file as shipped.
    const SHIPPED: &str = include_str!("../../../config/lookaround.toml");

    #[test]
    fn the_shipped_file_is_the_generated_one() {
        let generated = documented_defaults().expect("the defaults render");
        if generated != SHIPPED {
            let line = generated
                .lines()
                .zip(SHIPPED.lines())
                .position(|(a, b)| a != b)
                .map_or_else(|| "the end".to_owned(), |n| format!("line {}", n + 1));
            panic!(
                "config/lookaround.toml differs from the code's doc comments and defaults from {line}: \
                 run `cargo run -q -- config > config/lookaround.toml` and commit it"
            );
        }
    }

    #[test]
    fn the_generated_file_parses_to_the_defaults() {
        let generated = documented_defaults().expect("the defaults render");
        let parsed = Config::parse(&generated).expect("the generated file parses");
        assert_eq!(format!("{parsed:#?}"), format!("{:#?}", Config::default()));
    }

    #[test]
    fn every_key_has_a_text() {
        // Every key line (`key = value`, or `#key = value` in a table shown commented out) follows a comment
        // line: each field documents itself. Port bindings are explained once, in the [ports] text.
        let generated = documented_defaults().expect("the defaults render");
        let lines: Vec<&str> = generated.lines().collect();
        let mut table = "";
        for (n, line) in lines.iter().enumerate() {
            let code = line
                .strip_prefix('#')
                .filter(|c| !c.starts_with(' '))
                .unwrap_or(line);
            if code.starts_with('[') {
                table = code;
            } else if code.contains(" = ") && !line.starts_with("# ") && !table.starts_with("[ports.") {
                assert!(
                    lines[n - 1].starts_with("# "),
                    "line {}: `{line}` has no text above it",
                    n + 1
                );
            }
        }
    }

    #[test]
    fn the_commented_queue_table_uncommented_is_the_queue_defaults() {
        let generated = documented_defaults().expect("the defaults render");
        let start = generated.find("#[queue]").expect("the file shows [queue]");
        let table: String = generated[start..]
            .lines()
            .filter(|l| l.starts_with('#') && !l.starts_with("# ") && l != &"#")
            .map(|l| format!("{}\n", &l[1..]))
            .collect();
        let parsed = Config::parse(&table).expect("the [queue] table parses");
        let expected = Some(lookaround_queue::QueueConfig::default());
        assert_eq!(format!("{:?}", parsed.queue), format!("{expected:?}"));
    }

    #[test]
    fn large_integers_are_grouped() {
        assert_eq!(render(&toml::Value::Integer(67_108_864)), "67_108_864");
        assert_eq!(render(&toml::Value::Integer(99_999)), "99999");
        assert_eq!(render(&toml::Value::Integer(-1_000_000)), "-1_000_000");
        assert_eq!(render(&toml::Value::Float(f64::INFINITY)), "inf");
        assert_eq!(render(&toml::Value::Float(f64::from(0.3_f32))), "0.3");
        assert_eq!(render(&toml::Value::Float(10.0)), "10.0");
        assert_eq!(render(&toml::Value::Float(0.1)), "0.1");
        assert_eq!(
            render(&toml::Value::Float(0.005235987755982988)),
            "0.005235987755982988"
        );
    }
}
