//! Secrets never reach a file or a page: the value of every secret-bearing flag of a command line
//! is replaced by `(redacted)`, when a command line is recorded and again whenever one is read
//! (a run directory written before redaction existed may still hold one).

/// Flags whose value is a secret: never recorded, whatever file or page the command line goes to.
pub const SECRET_FLAGS: &[&str] = &["--token"];

/// What a command line holds in a file or a page: `args` with the value of every
/// [`SECRET_FLAGS`] flag (`--token T` or `--token=T`) replaced by `(redacted)`.
pub fn redact(args: impl IntoIterator<Item = String>) -> Vec<String> {
    let mut out = Vec::new();
    let mut secret_next = false;
    for arg in args {
        if std::mem::take(&mut secret_next) {
            out.push(REDACTED.to_string());
            continue;
        }
        match arg.split_once('=') {
            Some((flag, _)) if SECRET_FLAGS.contains(&flag) => {
                out.push(format!("{flag}={REDACTED}"));
            }
            _ => {
                secret_next = SECRET_FLAGS.contains(&arg.as_str());
                out.push(arg);
            }
        }
    }
    out
}

/// What replaces a secret.
pub const REDACTED: &str = "(redacted)";

/// [`redact`] every array of strings anywhere in `value` (a whole `manifest.json` or `run.json`
/// read as JSON, to be shown as it is): a command line is such an array, wherever a format puts
/// it.
pub fn redact_json(value: &mut serde_json::Value) {
    use serde_json::Value;
    match value {
        Value::Array(items) => {
            if items.iter().all(Value::is_string) {
                let args = items.iter().filter_map(|v| v.as_str().map(str::to_string));
                *items = redact(args).into_iter().map(Value::String).collect();
            } else {
                items.iter_mut().for_each(redact_json);
            }
        }
        Value::Object(map) => map.values_mut().for_each(redact_json),
        _ => {}
    }
}

/// Deserialize a command line, redacted.
pub(crate) fn deserialize_redacted<'de, D>(d: D) -> Result<Vec<String>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    let args = <Vec<String> as serde::Deserialize>::deserialize(d)?;
    Ok(redact(args))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_of_a_secret_flag_are_redacted_in_arrays_and_json() {
        let args = [
            "coordinator",
            "--token",
            "s3cret",
            "--token=s3cret",
            "--trials",
            "2",
        ];
        let got = redact(args.iter().map(|s| s.to_string()));
        assert_eq!(
            got,
            [
                "coordinator",
                "--token",
                REDACTED,
                "--token=(redacted)",
                "--trials",
                "2"
            ]
        );
        let mut json = serde_json::json!({
            "provenance": {"host": {"command_line": args, "cores": 2}},
            "sessions": [{"provenance": {"host": {"command_line": ["c", "--token", "s3cret"]}}}],
            "mixed": ["--token", 1],
        });
        redact_json(&mut json);
        let text = json.to_string();
        assert!(!text.contains("s3cret"), "{text}");
        assert!(text.contains("\"--trials\",\"2\""), "{text}");
    }
}
