//! Reading a config or job from its TOML text, with errors of one paragraph that name the file,
//! the key by its path in the document (`[section] key`, `[aqrd] exclude[0].xi`), what is
//! allowed and the line and column; how messages write numbers ([`num`]); and the keys in which
//! two TOML texts differ ([`toml_differences`]), which the refusals to resume a file list.

use crate::error::InputError;

/// A number as written in messages: plain where that is short (0.95, 2048), with an exponent
/// for very small or large magnitudes (1e-12, not 0.000000000001).
pub fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (v.abs() < 1e-4 || v.abs() >= 1e16) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Deserializes a config or job from its TOML `text`; `source` names it in errors. The error
/// names the key by its path in the document (`serde_path_to_error`) and the line and column
/// from the toml error's span (`toml_error`; syntax errors: `syntax_error`).
pub fn from_toml<T: serde::de::DeserializeOwned>(
    source: &str,
    text: &str,
) -> Result<T, InputError> {
    let de = toml::Deserializer::parse(text).map_err(|e| syntax_error(source, text, &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| toml_error(source, text, &e))
}

/// Where in a text a toml error is: the line and column (1-based) of its span's start and the
/// byte range of that line.
struct TextPosition {
    line_no: usize,
    column: usize,
    line: std::ops::Range<usize>,
}

impl TextPosition {
    fn of(text: &str, start: usize) -> TextPosition {
        let mut at = start.min(text.len());
        while !text.is_char_boundary(at) {
            at -= 1;
        }
        let before = &text[..at];
        let line_no = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let line_end = text[line_start..]
            .find('\n')
            .map_or(text.len(), |i| line_start + i);
        let column = before[line_start..].chars().count() + 1;
        TextPosition {
            line_no,
            column,
            line: line_start..line_end,
        }
    }

    /// "(line L, column C)", the end of every positioned message.
    fn words(&self) -> String {
        format!("(line {}, column {})", self.line_no, self.column)
    }
}

/// Turns a TOML syntax error (the document does not parse) into one paragraph that names the
/// file and the line and column: a key given twice is named (`[section] key`, the table
/// header at or above it and the key of its line), other errors keep toml's own words, e.g.
/// `x.toml: is not valid TOML: unclosed table, expected `]` (line 2, column 8)`.
fn syntax_error(source: &str, text: &str, e: &toml::de::Error) -> InputError {
    let msg = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else {
        return InputError::whole(source, msg);
    };
    let pos = TextPosition::of(text, span.start);
    let where_ = pos.words();
    if msg != "duplicate key" {
        return InputError::whole(source, format!("is not valid TOML: {msg} {where_}"));
    }
    let line = text[pos.line.clone()].trim();
    // The table the key is in: the last `[header]` line at or above it.
    let section = text[..pos.line.end]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.split('#').next().unwrap_or(l).trim().to_string());
    let line_key = line
        .split_once('=')
        .filter(|_| !line.starts_with('['))
        .map(|(k, _)| k.trim().trim_matches('"').to_string());
    let key = match (section, line_key) {
        (Some(s), Some(k)) => format!("{s} {k}"),
        (None, Some(k)) => k,
        (Some(s), None) => s,
        (None, None) => String::new(),
    };
    InputError::new(source, key, format!("is given twice {where_}"))
}

/// One step of the path to a key: a table's key or a list's index.
enum KeyStep<'a> {
    Key(&'a str),
    Index(usize),
}

/// The steps of a `serde_path_to_error` path.
fn key_steps(path: &serde_path_to_error::Path) -> Vec<KeyStep<'_>> {
    path.iter()
        .map(|segment| match segment {
            serde_path_to_error::Segment::Seq { index } => KeyStep::Index(*index),
            serde_path_to_error::Segment::Map { key } => KeyStep::Key(key),
            serde_path_to_error::Segment::Enum { variant } => KeyStep::Key(variant),
            serde_path_to_error::Segment::Unknown => KeyStep::Key("?"),
        })
        .collect()
}

/// A key as TOML writes it: bare where it may be (letters, digits, `_`, `-`), quoted otherwise
/// (an empty key, one with a dot or a space).
fn toml_key(k: &str) -> String {
    let bare = !k.is_empty()
        && k.chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == '-');
    if bare {
        k.to_string()
    } else {
        format!("{k:?}")
    }
}

/// A key path as messages write it: `[section] key`, `[aqrd] exclude[0].xi`; a top-level key
/// alone is `[name]` where the document makes it a section (a table, or a list of tables),
/// plain `name` otherwise.
fn key_name(steps: &[KeyStep], doc: Option<&toml::Table>) -> String {
    let mut rest = String::new();
    for step in steps.iter().skip(1) {
        match step {
            KeyStep::Key(k) if rest.is_empty() => rest += &toml_key(k),
            KeyStep::Key(k) => rest += &format!(".{}", toml_key(k)),
            KeyStep::Index(i) => rest += &format!("[{i}]"),
        }
    }
    let first = match steps.first() {
        None => return rest,
        Some(KeyStep::Index(i)) => return format!("[{i}]{rest}"),
        Some(KeyStep::Key(k)) => *k,
    };
    let section = |v: &toml::Value| match v {
        toml::Value::Table(_) => true,
        toml::Value::Array(a) => !a.is_empty() && a.iter().all(toml::Value::is_table),
        _ => false,
    };
    let shown = toml_key(first);
    if !rest.is_empty() {
        format!("[{shown}] {rest}")
    } else if doc.and_then(|d| d.get(first)).is_some_and(section) {
        format!("[{shown}]")
    } else {
        shown
    }
}

/// Turns a toml/serde deserialization error into one paragraph that names the file, the key
/// (`[section] key`, from the error's path in the document), what is allowed and the line and
/// column (from the toml error's span), e.g.
/// `x.toml: [system] n must be a non-negative integer (got string "64") (line 2, column 5)`.
/// serde's description of the error is reworded where it is one of the known kinds (unknown
/// key, wrong type or value, missing key) and kept as it is otherwise.
fn toml_error(
    source: &str,
    text: &str,
    e: &serde_path_to_error::Error<toml::de::Error>,
) -> InputError {
    let inner = e.inner();
    let msg = inner.message().trim().replace('\n', " ");
    let doc = text.parse::<toml::Table>().ok();
    let mut steps = key_steps(e.path());
    let key = key_name(&steps, doc.as_ref());
    let Some(span) = inner.span() else {
        return InputError::new(source, key, msg);
    };
    let where_ = TextPosition::of(text, span.start).words();
    let message = if let Some(rest) = msg.strip_prefix("unknown field ") {
        // "`nn`, expected one of `n`, `phi`" / "`foo`, expected `xi` or `amplitudes`"
        let allowed = rest.split_once(", expected ").map_or("", |(_, a)| a);
        let allowed = allowed.trim_start_matches("one of ");
        if allowed.is_empty() {
            format!("is not a known key {where_}")
        } else {
            format!("is not a known key; allowed: {allowed} {where_}")
        }
    } else if let Some((got, want)) = msg
        .strip_prefix("invalid type: ")
        .or_else(|| msg.strip_prefix("invalid value: "))
        .and_then(|r| r.split_once(", expected "))
    {
        format!("must be {} (got {got}) {where_}", expected_in_words(want))
    } else if let Some(field) = msg.strip_prefix("missing field ") {
        // The path leads to the table that lacks the key; serde names the key.
        steps.push(KeyStep::Key(field.trim_matches('`')));
        let key = key_name(&steps, doc.as_ref());
        return InputError::new(source, key, format!("is required but missing {where_}"));
    } else if key.is_empty() {
        format!("is not valid TOML: {msg} {where_}")
    } else {
        format!("is not valid: {msg} {where_}")
    };
    InputError::new(source, key, message)
}

/// serde's name of an expected type, in words.
fn expected_in_words(want: &str) -> String {
    match want.trim() {
        "usize" | "u64" | "u32" | "u16" | "u8" => "a non-negative integer".into(),
        "f64" | "f32" => "a number".into(),
        "a boolean" | "bool" => "true or false".into(),
        "a string" | "a borrowed string" | "string" => "a string".into(),
        "a sequence" => "a list [...]".into(),
        w if w.starts_with("struct ") || w == "a map" => "a table".into(),
        w => w.into(),
    }
}

/// The keys whose values differ between two TOML texts (a config, a job file), as
/// "key: a → b" for top-level keys and `"[section] key: a → b"` for the keys of a table, in
/// sorted order; a key present in one text only shows "(none)" for the other. A text that does
/// not parse counts as empty.
pub fn toml_differences(a: &str, b: &str) -> Vec<String> {
    let parse = |t: &str| t.parse::<toml::Table>().unwrap_or_default();
    let (a, b) = (parse(a), parse(b));
    let show = |v: Option<&toml::Value>| match v {
        None => "(none)".to_string(),
        Some(toml::Value::Float(f)) => num(*f),
        Some(v) => v.to_string(),
    };
    let sorted_keys = |x: &toml::Table, y: &toml::Table| {
        let mut keys: Vec<String> = x.keys().chain(y.keys()).cloned().collect();
        keys.sort();
        keys.dedup();
        keys
    };
    let empty = toml::Table::new();
    let (mut scalars, mut sections) = (Vec::new(), Vec::new());
    for k in sorted_keys(&a, &b) {
        let (va, vb) = (a.get(&k), b.get(&k));
        let is_table = |v: Option<&toml::Value>| v.is_none_or(|v| v.is_table());
        if is_table(va) && is_table(vb) {
            let ta = va.and_then(|v| v.as_table()).unwrap_or(&empty);
            let tb = vb.and_then(|v| v.as_table()).unwrap_or(&empty);
            for key in sorted_keys(ta, tb) {
                let (x, y) = (ta.get(&key), tb.get(&key));
                if x != y {
                    sections.push(format!("[{k}] {key}: {} → {}", show(x), show(y)));
                }
            }
        } else if va != vb {
            scalars.push(format!("{k}: {} → {}", show(va), show(vb)));
        }
    }
    scalars.extend(sections);
    scalars
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use crate::sweep::job::Job;

    /// (key, message) of the error a config text gets.
    fn config_error(text: &str) -> (String, String) {
        let e = Config::from_toml_str(text, "x.toml").expect_err("refused");
        (e.key, e.message)
    }

    /// (key, message) of the error a job text gets.
    fn job_error(text: &str) -> (String, String) {
        let e = Job::parse(text, "j.toml").expect_err("refused");
        (e.key, e.message)
    }

    const JOB_HEAD: &str = "config = \"x\"\n[seeds]\nfirst = 0\ncount = 1\n";

    #[test]
    fn config_errors_name_the_key_by_its_path() {
        let (key, message) = config_error("[minimizer]\nfoo = 1\n");
        assert_eq!(key, "[minimizer] foo");
        assert!(message.starts_with("is not a known key; allowed: `ftol`"));
        assert!(message.ends_with("(line 2, column 1)"), "{message}");
        // The same key in an inline table or as a dotted key.
        assert_eq!(config_error("system = { nn = 1 }\n").0, "[system] nn");
        assert_eq!(config_error("system.nn = 1\n").0, "[system] nn");
        // A section, and a top-level key that is not one.
        assert_eq!(config_error("[sytem]\nn = 64\n").0, "[sytem]");
        let (key, message) = config_error("system = 5\n");
        assert_eq!(key, "system");
        assert_eq!(
            message,
            "must be a table (got integer `5`) (line 1, column 10)"
        );
        let (key, message) = config_error("[system]\nn = \"64\"\n");
        assert_eq!(key, "[system] n");
        assert_eq!(
            message,
            "must be a non-negative integer (got string \"64\") (line 2, column 5)"
        );
    }

    #[test]
    fn syntax_errors_give_the_position() {
        let (key, message) = config_error("[system]\nphi = 0.9\nphi = 0.8\n");
        assert_eq!(key, "[system] phi");
        assert_eq!(message, "is given twice (line 3, column 1)");
        let (key, message) = config_error("[system\n");
        assert_eq!(key, "");
        assert!(message.starts_with("is not valid TOML: "), "{message}");
        assert!(message.ends_with("(line 1, column 8)"), "{message}");
    }

    #[test]
    fn job_errors_name_entries_of_lists() {
        let (key, message) = job_error(&format!(
            "{JOB_HEAD}[aqrd]\nxi = [1.0]\namplitudes = [0.001]\n[[aqrd.exclude]]\nxi = 1.0\nfoo = 2\n"
        ));
        assert_eq!(key, "[aqrd] exclude[0].foo");
        assert_eq!(
            message,
            "is not a known key; allowed: `xi` or `amplitudes` (line 10, column 1)"
        );
        let (key, message) = job_error(&format!(
            "{JOB_HEAD}[aqrd]\nxi = [1.0]\namplitudes = [0.001]\nexclude = [{{ xi = 1.0 }}]\n"
        ));
        assert_eq!(key, "[aqrd] exclude[0].amplitudes");
        assert!(message.starts_with("is required but missing"), "{message}");
        let (key, _) = job_error(&format!("{JOB_HEAD}[aqs]\namplitudes = [0.001, \"a\"]\n"));
        assert_eq!(key, "[aqs] amplitudes[1]");
        assert_eq!(job_error("config = \"x\"\n").0, "seeds");
        assert_eq!(
            job_error("config = \"x\"\n[seeds]\nfirst = 0\n").0,
            "[seeds] count"
        );
    }
}
