//! Task, action and recording names become file and directory names (`<models>/<task>/<action>.json`,
//! report pages), so every name is checked where it enters (dataset directory, CSV label,
//! model file, command-line flag): a label `../../x` or `/etc/x` must never make a command
//! write outside its output directory.

use crate::error::excerpt;

/// Longest name accepted, in bytes (file systems allow 255; the `.json` suffix needs room).
pub const MAX_NAME_BYTES: usize = 128;

/// Why `name` cannot be a task, action or recording name, or `None` when it can.
///
/// Allowed: 1..=`MAX_NAME_BYTES` bytes of letters, digits (any script), `_`, `-`, `.`, `+`,
/// and inner spaces; not starting with `.` or a space (so never `.`, `..` or a hidden file),
/// not ending with a space. No separator (`/`, `\`), no `:`, no control character, so a
/// name is one plain path component on every platform.
pub fn problem(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("a name must not be empty".into());
    }
    if name.len() > MAX_NAME_BYTES {
        return Some(format!(
            "name {} is {} bytes, longer than the {MAX_NAME_BYTES} allowed",
            excerpt(name),
            name.len()
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|&c| !(c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | '+' | ' ')))
    {
        return Some(format!(
            "name {} contains {c:?}; names may hold only letters, digits, '_', '-', '.', '+' and inner spaces",
            excerpt(name)
        ));
    }
    if name.starts_with(['.', ' ']) || name.ends_with(' ') {
        return Some(format!(
            "name {} must not start with '.' or a space, nor end with a space",
            excerpt(name)
        ));
    }
    None
}

/// `Ok` when `name` is safe as one path component, else the reason.
pub fn check(name: &str) -> std::result::Result<(), String> {
    problem(name).map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_names_pass_and_escapes_fail() {
        for ok in [
            "peg_in_hole",
            "grasp",
            "rec_000",
            "Approach-2",
            "pour milk",
            "v1.2",
            "größe",
        ] {
            assert_eq!(problem(ok), None, "{ok}");
        }
        for bad in [
            "",
            ".",
            "..",
            "../x",
            "../../../escaped/x",
            "/etc/passwd",
            "a/b",
            "a\\b",
            "c:x",
            ".hidden",
            " lead",
            "trail ",
            "new\nline",
            "nul\0",
        ] {
            assert!(problem(bad).is_some(), "{bad:?} accepted");
        }
        assert!(problem(&"a".repeat(MAX_NAME_BYTES)).is_none());
        let long = problem(&"a".repeat(100_000)).unwrap();
        assert!(long.len() < 200, "{long}");
    }
}
