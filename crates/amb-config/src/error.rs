//! The one error of every configuration file ([`ConfigError`]), the
//! mapping of the toml crate's errors onto it (line, dotted key, span), and
//! the reading of a file.

use std::ops::Range;
use std::path::Path;

/// Numbers in messages: plain decimals in the usual range, exponent
/// notation for very small or large magnitudes (`0.0003`, `1e-5`, `1e7`).
/// The one number formatter of the project, amb-rotor's, re-exported from
/// amb-plant (the rotor's and the plant's own errors use it).
pub use amb_plant::{format_number, format_number_in};

/// What kind of mistake a [`ConfigError`] reports, for callers that branch
/// on it (the message says the rest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[non_exhaustive]
pub enum ConfigErrorKind {
    /// The file could not be read (missing, unreadable, not UTF-8).
    Unreadable,
    /// The text is not valid TOML.
    Syntax,
    /// A key or table the file kind does not have (misspelt, or not
    /// allowed where it stands).
    UnknownKey,
    /// A required key is missing.
    MissingKey,
    /// A value of the wrong type (a string for a number, an array for a
    /// table, ...).
    WrongType,
    /// A number outside its allowed range.
    OutOfRange,
    /// Values that disagree: with each other (both of two exclusive keys,
    /// a limit beyond another key's), or with another file (the rig's name,
    /// its clearances, its amplifier).
    Inconsistent,
    /// Any other value a key may not have (a name that is not among the
    /// allowed choices, an empty list, ...).
    #[default]
    Invalid,
}

/// A configuration file that could not be loaded.
///
/// Shown as `{file}: {message}`; the message is a complete sentence that
/// names the key, the value and the allowed range where there is one. The
/// other fields give the same facts apart for programs. The optional
/// facts are boxed (`value.as_deref()` reads one as a `&str`): the error
/// stays small enough for the `Result`s of every loader.
#[derive(Debug, Clone, PartialEq, Default, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ConfigError {
    /// The file (as given, or the `origin` passed to the parse functions).
    pub file: String,
    /// Dotted key path, e.g. `amb1.air_gap_m`; empty when the error is not
    /// about one key (unreadable file, TOML syntax).
    pub key: String,
    /// What is wrong, a complete sentence naming key, value and allowed
    /// range where there is one.
    pub message: String,
    /// The offending value as the message shows it (`-0.0003`,
    /// `"heavy"`), when there is one.
    pub value: Option<Box<str>>,
    /// The allowed range or choices as the message shows them
    /// (`1e-5 ..= 0.01`), when there is one.
    pub allowed: Option<Box<str>>,
    /// Byte span of the error in the file's text: the toml crate's span
    /// for TOML errors, else the `key = value` line (or `[table]` header)
    /// of [`Self::key`] where the file writes it; `None` when the key is
    /// not written (a default) or the error is not about the text.
    pub span: Option<Box<Range<usize>>>,
    pub(crate) kind: ConfigErrorKind,
}

/// The longest name a file may give (`name`, `rig_name`, a disk's or
/// sleeve's name), characters.
pub const MAX_NAME_CHARS: usize = 128;

/// The longest error message, bytes: a longer one (a value of a megabyte
/// quoted in it) is cut, saying how long it was.
pub const MAX_MESSAGE_BYTES: usize = 2048;

/// `message`, cut at a character boundary to at most [`MAX_MESSAGE_BYTES`]
/// bytes plus a note of its length.
fn clip(mut message: String) -> String {
    if message.len() > MAX_MESSAGE_BYTES {
        let total = message.len();
        let mut at = MAX_MESSAGE_BYTES;
        while !message.is_char_boundary(at) {
            at -= 1;
        }
        message.truncate(at);
        message.push_str(&format!("... (message cut: {total} bytes)"));
    }
    message
}

impl ConfigError {
    /// An error about `key` of `file`; `message` is the whole sentence
    /// shown after the file name. Kind [`ConfigErrorKind::Invalid`] (see
    /// [`Self::with_kind`]).
    pub fn new(
        file: impl Into<String>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            file: file.into(),
            key: key.into(),
            message: clip(message.into()),
            ..Self::default()
        }
    }

    /// `Ok` when the name `value` of `key` has 1 ..= [`MAX_NAME_CHARS`]
    /// characters and no control character; else an error that shows its
    /// first 40 characters and its length, never the whole of it.
    pub fn check_name(file: &str, key: &str, value: &str) -> Result<(), Self> {
        let n = value.chars().count();
        if (1..=MAX_NAME_CHARS).contains(&n) && !value.chars().any(char::is_control) {
            return Ok(());
        }
        let shown: String = value.chars().take(40).collect();
        let more = if n > 40 { "..." } else { "" };
        Err(Self::at_key(
            file,
            key,
            format!(
                "{shown:?}{more} ({n} characters) is not a name (allowed: 1 ..= {MAX_NAME_CHARS} characters, no control characters)"
            ),
        ))
    }

    /// An error about `key` whose message starts with the key:
    /// `{key}: {what}` (just `what` when `key` is empty).
    pub fn at_key(file: impl Into<String>, key: impl Into<String>, what: impl AsRef<str>) -> Self {
        let key = key.into();
        let what = what.as_ref();
        let message = if key.is_empty() {
            what.to_string()
        } else {
            format!("{key}: {what}")
        };
        Self::new(file, key, message)
    }

    /// `{key} = {value} is out of range (allowed {min} ..= {max})`, kind
    /// [`ConfigErrorKind::OutOfRange`].
    pub fn out_of_range(
        file: impl Into<String>,
        key: impl Into<String>,
        value: f64,
        min: f64,
        max: f64,
    ) -> Self {
        let key = key.into();
        let (v, allowed) = (
            format_number(value),
            format!("{} ..= {}", format_number(min), format_number(max)),
        );
        let message = format!("{key} = {v} is out of range (allowed {allowed})");
        Self::new(file, key, message)
            .with_kind(ConfigErrorKind::OutOfRange)
            .with_value(v)
            .with_allowed(allowed)
    }

    /// `Ok` when `value` is finite and in `min ..= max`, else
    /// [`Self::out_of_range`].
    pub fn check_range(
        file: &str,
        key: impl Into<String>,
        value: f64,
        min: f64,
        max: f64,
    ) -> Result<(), Self> {
        if value.is_finite() && (min..=max).contains(&value) {
            Ok(())
        } else {
            Err(Self::out_of_range(file, key, value, min, max))
        }
    }

    /// A file that cannot be read: `cannot read the file: {e}`.
    pub fn unreadable(file: impl Into<String>, e: &std::io::Error) -> Self {
        Self::new(file, "", format!("cannot read the file: {e}"))
            .with_kind(ConfigErrorKind::Unreadable)
    }

    /// The same error of another kind.
    pub fn with_kind(mut self, kind: ConfigErrorKind) -> Self {
        self.kind = kind;
        self
    }

    /// The same error with the offending value.
    pub fn with_value(mut self, value: impl Into<String>) -> Self {
        self.value = Some(value.into().into_boxed_str());
        self
    }

    /// The same error with the allowed range or choices.
    pub fn with_allowed(mut self, allowed: impl Into<String>) -> Self {
        self.allowed = Some(allowed.into().into_boxed_str());
        self
    }

    /// The same error with its byte span in the file's text.
    pub fn with_span(mut self, span: Range<usize>) -> Self {
        self.span = Some(Box::new(span));
        self
    }

    /// The same error with its span found in `text` (the file's text) from
    /// its key ([`key_span`]), unless it has one.
    pub fn located_in(mut self, text: &str) -> Self {
        if self.span.is_none() {
            self.span = key_span(text, &self.key).map(Box::new);
        }
        self
    }

    /// What kind of mistake this is.
    pub fn kind(&self) -> ConfigErrorKind {
        self.kind
    }
}

/// The largest file the project reads (a config, a board profile, a
/// motion recording), bytes: 64 MiB.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// Reads a text file the project takes as input: it must be a regular
/// file (a FIFO would block, `/dev/zero` would never end) of at most
/// [`MAX_FILE_BYTES`]; the error says which rule it broke.
pub fn read_text(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a FIFO, device or directory is refused)",
        ));
    }
    let too_big = || {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than the limit of {MAX_FILE_BYTES} bytes (64 MiB)"),
        )
    };
    if meta.len() > MAX_FILE_BYTES {
        return Err(too_big());
    }
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(too_big());
    }
    Ok(text)
}

/// Read a configuration file ([`read_text`]); the error names it.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    read_text(path).map_err(|e| ConfigError::unreadable(path.display().to_string(), &e))
}

// ---------------------------------------------------------------- TOML errors

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The dotted key at a byte offset: the enclosing `[table]` header plus the
/// key of that line (when the line is a `key = value` line).
pub(crate) fn key_at(text: &str, offset: usize) -> String {
    let offset = offset.min(text.len());
    let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
    let line = &text[line_start..line_end];
    let header_of = |l: &str| -> Option<String> {
        let t = l.trim();
        if t.starts_with('[') {
            let inner = t.trim_start_matches('[');
            let end = inner.find(']')?;
            Some(inner[..end].trim().replace(' ', ""))
        } else {
            None
        }
    };
    if let Some(h) = header_of(line) {
        return h;
    }
    let table = text[..line_start]
        .lines()
        .rev()
        .find_map(header_of)
        .unwrap_or_default();
    // A comment line has no key, whatever it holds.
    let code = if line.trim_start().starts_with('#') {
        ""
    } else {
        line
    };
    let key = code
        .split('=')
        .next()
        .map(str::trim)
        .filter(|k| !k.is_empty() && code.contains('='))
        .unwrap_or("");
    match (table.is_empty(), key.is_empty()) {
        (_, true) => table,
        (true, false) => key.to_string(),
        (false, false) => format!("{table}.{key}"),
    }
}

/// The byte span of a dotted key in a TOML text: its `key = value` line
/// (trimmed) or its `[table]` header; `t[2].k` is `k` of the third `[[t]]`.
/// `None` when the text does not write the key (a default, a key of an
/// inline table, an empty key).
pub fn key_span(text: &str, key: &str) -> Option<Range<usize>> {
    if key.is_empty() {
        return None;
    }
    let mut table = String::new();
    let mut arrays: Vec<(String, usize)> = Vec::new();
    let mut start = 0;
    for line in text.split_inclusive('\n') {
        let at = start;
        start += line.len();
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let lead = line.len() - line.trim_start().len();
        let span = at + lead..at + lead + t.len();
        if let Some(inner) = t.strip_prefix("[[") {
            let name = inner
                .split("]]")
                .next()
                .unwrap_or("")
                .trim()
                .replace(' ', "");
            let n = match arrays.iter_mut().find(|(a, _)| *a == name) {
                Some((_, n)) => {
                    *n += 1;
                    *n
                }
                None => {
                    arrays.push((name.clone(), 0));
                    0
                }
            };
            table = format!("{name}[{n}]");
        } else if let Some(inner) = t.strip_prefix('[') {
            table = inner
                .split(']')
                .next()
                .unwrap_or("")
                .trim()
                .replace(' ', "");
        } else if let Some((k, _)) = t.split_once('=') {
            let k = k.trim().trim_matches('"');
            let full = if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            };
            if full == key {
                return Some(span);
            }
            continue;
        } else {
            continue;
        }
        if table == key {
            return Some(span);
        }
    }
    None
}

/// The first backquoted name in a serde message (`unknown field `x``).
fn quoted(msg: &str) -> Option<&str> {
    let a = msg.find('`')? + 1;
    let b = msg[a..].find('`')? + a;
    Some(&msg[a..b])
}

/// A TOML error's message on one line; the toml crate says nothing for
/// some lexer errors (a control character in a comment): then
/// `unexpected character`.
fn toml_message(e: &toml::de::Error) -> String {
    let msg = e.message().trim().replace('\n', "; ");
    if msg.is_empty() {
        "unexpected character".into()
    } else {
        msg
    }
}

/// A deserialisation error (unknown key, missing key, wrong type) of a
/// syntactically valid text.
fn toml_error(file: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let msg = toml_message(e);
    let Some(span) = e.span() else {
        return ConfigError::new(file, "", format!("invalid TOML: {msg}"));
    };
    let (line, col) = line_col(text, span.start);
    let mut key = key_at(text, span.start);
    let written = text.get(span.clone()).unwrap_or("").trim();
    let (message, kind) = if msg.starts_with("unknown field") {
        (
            format!("line {line}: unknown key `{key}` ({msg})"),
            ConfigErrorKind::UnknownKey,
        )
    } else if msg.starts_with("missing field") {
        // The span covers the table that lacks the field: a `[header]`
        // section, an inline `{ ... }` table, or (otherwise) the root.
        let field = quoted(&msg).unwrap_or("?");
        key = if written.starts_with('[') || written.starts_with('{') {
            format!("{key}.{field}")
        } else {
            field.to_string()
        };
        (format!("missing key `{key}`"), ConfigErrorKind::MissingKey)
    } else if key.is_empty() {
        (
            format!("TOML syntax error at line {line}, column {col}: {msg}"),
            ConfigErrorKind::Syntax,
        )
    } else {
        let kind = if msg.starts_with("invalid type") {
            ConfigErrorKind::WrongType
        } else {
            ConfigErrorKind::Invalid
        };
        (format!("line {line}: {key}: {msg}"), kind)
    };
    let mut err = ConfigError::new(file, key, message)
        .with_kind(kind)
        .with_span(span);
    if matches!(kind, ConfigErrorKind::WrongType | ConfigErrorKind::Invalid) && !written.is_empty()
    {
        err = err.with_value(written);
    }
    err
}

/// The TOML syntax error of a text, if any: `TOML syntax error at line L,
/// column C (key): what` (`with_key`: the dotted key at the error, where
/// there is one).
fn syntax_error(text: &str, origin: &str, with_key: bool) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>().map_err(|e| {
        let msg = toml_message(&e);
        let Some(span) = e.span() else {
            return ConfigError::new(origin, "", format!("TOML syntax error: {msg}"))
                .with_kind(ConfigErrorKind::Syntax);
        };
        let (line, col) = line_col(text, span.start);
        let key = key_at(text, span.start);
        let at = if key.is_empty() || !with_key {
            String::new()
        } else {
            format!(" ({key})")
        };
        ConfigError::new(
            origin,
            key,
            format!("TOML syntax error at line {line}, column {col}{at}: {msg}"),
        )
        .with_kind(ConfigErrorKind::Syntax)
        .with_span(span)
    })
}

/// A TOML text as a table (for files read key by key, the motion file);
/// a syntax error says where, without the key.
pub(crate) fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    syntax_error(text, origin, false)
}

/// [`parse_toml`]; `key_in_syntax`: a syntax error names the dotted key
/// at it.
pub(crate) fn deserialize<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
    key_in_syntax: bool,
) -> Result<T, ConfigError> {
    // Syntax first: a syntax error is reported as one, not as a bad value
    // of the key on its line.
    syntax_error(text, origin, key_in_syntax)?;
    toml::from_str(text).map_err(|e| toml_error(origin, text, &e))
}

/// Parse a TOML file's text into `T` (a `deny_unknown_fields` serde form);
/// errors on one line naming the file, the line and the dotted key
/// (unknown key, missing key, wrong type, TOML syntax), as for rig and
/// controller files. For other configuration files of the rig (the CAN
/// link file).
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    origin: &str,
) -> Result<T, ConfigError> {
    deserialize(text, origin, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_print_like_an_operator_writes_them() {
        let num = format_number;
        assert_eq!(num(-0.0003), "-0.0003");
        assert_eq!(num(1e-5), "1e-5");
        assert_eq!(num(0.01), "0.01");
        assert_eq!(num(10000.0), "10000");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(1e7), "1e7");
    }

    #[test]
    fn key_at_finds_table_and_key() {
        let t = "name = \"x\"\n[amb1]\nz_m = 0.0\n  air_gap_m = 1\n[axis.x1]\nkp = 3\n";
        assert_eq!(key_at(t, t.find("air_gap").unwrap()), "amb1.air_gap_m");
        assert_eq!(key_at(t, t.find("\"x\"").unwrap()), "name");
        assert_eq!(key_at(t, t.find("kp").unwrap()), "axis.x1.kp");
        assert_eq!(key_at(t, t.find("[amb1]").unwrap()), "amb1");
    }

    #[test]
    fn key_span_finds_lines_headers_and_array_elements() {
        let t = "name = \"x\"\n[amb1]\n  air_gap_m = 1 # m\n[[s]]\nv = 1\n[[s]]\nv = 2\n";
        let at = |k: &str| key_span(t, k).map(|s| &t[s]);
        assert_eq!(at("name"), Some("name = \"x\""));
        assert_eq!(at("amb1"), Some("[amb1]"));
        assert_eq!(at("amb1.air_gap_m"), Some("air_gap_m = 1 # m"));
        assert_eq!(at("s[1].v"), Some("v = 2"));
        assert_eq!(at("s[1]"), Some("[[s]]"));
        assert_eq!(at("amb1.z_m"), None);
        assert_eq!(at(""), None);
    }

    #[test]
    fn toml_errors_have_kinds_and_spans() {
        #[derive(serde::Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct T {
            a: f64,
            b: f64,
        }
        let e = parse_toml::<T>("a = 1\nb = = 2\n", "f").unwrap_err();
        assert_eq!(e.kind(), ConfigErrorKind::Syntax);
        assert_eq!(e.key, "b");
        assert!(e.span.is_some());
        let e = parse_toml::<T>("a = 1\nb = \"x\"\n", "f").unwrap_err();
        assert_eq!(e.kind(), ConfigErrorKind::WrongType);
        assert_eq!(e.value.as_deref(), Some("\"x\""));
        assert_eq!(
            e.to_string(),
            "f: line 2: b: invalid type: string \"x\", expected f64"
        );
        let e = parse_toml::<T>("a = 1\n", "f").unwrap_err();
        assert_eq!(e.kind(), ConfigErrorKind::MissingKey);
        assert_eq!(e.to_string(), "f: missing key `b`");
        let e = parse_toml::<T>("a = 1\nb = 2\nc = 3\n", "f").unwrap_err();
        assert_eq!(e.kind(), ConfigErrorKind::UnknownKey);
        assert_eq!(e.key, "c");
        let e = ConfigError::out_of_range("f", "a", -1.0, 0.0, 1e-5);
        assert_eq!(
            e.to_string(),
            "f: a = -1 is out of range (allowed 0 ..= 1e-5)"
        );
        assert_eq!(e.kind(), ConfigErrorKind::OutOfRange);
        assert_eq!(e.value.as_deref(), Some("-1"));
        assert_eq!(e.allowed.as_deref(), Some("0 ..= 1e-5"));
        let e = read(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert_eq!(e.kind(), ConfigErrorKind::Unreadable);
    }
}
