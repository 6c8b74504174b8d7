//! Event channels of a recording (issue 11): besides the paper's one `event` stream (any
//! object), optional per-object streams, columns `event:<channel>` in the CSV (0/1 each).
//!
//! **What an absent channel means.** A recording that has channels lists every object whose
//! touching it observed: a channel it lacks is an object that was never touched (all 0). A
//! recording with no channel at all says nothing about objects, so channel scores skip it
//! (`model::channels`). The `event` stream is not checked against the channels: an importer
//! may OR them into it (KIT does) or derive it otherwise.

use crate::error::{Error, Result};

/// Most channels a recording may carry (each costs one PSM per action model).
pub const MAX_CHANNELS: usize = 32;

/// Prefix of a channel's CSV column: `event:cup`.
pub const COLUMN_PREFIX: &str = "event:";

/// One event channel: its name and one flag per sample.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Channel {
    /// Object name, the part after `event:` in the CSV header (checked by `name_problem`).
    pub name: String,
    /// One flag per sample of the recording: an event of this object at that sample.
    pub bits: Vec<bool>,
}

/// Longest channel name, in bytes.
pub const MAX_NAME_BYTES: usize = 64;

/// Why `name` cannot be a channel name (it becomes a column header and a model-file key), or
/// `None`: a plain name (`names::problem`) of at most `MAX_NAME_BYTES` bytes.
pub fn name_problem(name: &str) -> Option<String> {
    if name.len() > MAX_NAME_BYTES {
        return Some(format!(
            "channel name {} is {} bytes, longer than the {MAX_NAME_BYTES} allowed",
            crate::error::excerpt(name),
            name.len()
        ));
    }
    crate::names::problem(name)
}

/// Check a set of channels for a recording of `n` samples: bounded count, valid and distinct
/// names, one flag per sample. The error names the field `channels` and the channel.
pub fn check(channels: &[Channel], n: usize) -> Result<()> {
    if channels.len() > MAX_CHANNELS {
        return Err(Error::invalid(
            "channels",
            format!(
                "{} event channels, at most {MAX_CHANNELS} are allowed",
                channels.len()
            ),
        ));
    }
    for (i, c) in channels.iter().enumerate() {
        if let Some(p) = name_problem(&c.name) {
            return Err(Error::invalid("channels", p));
        }
        if channels[..i].iter().any(|d| d.name == c.name) {
            return Err(Error::invalid(
                "channels",
                format!("channel {:?} appears more than once", c.name),
            ));
        }
        if c.bits.len() != n {
            return Err(Error::invalid(
                "channels",
                format!(
                    "channel {:?} has {} samples, `t` has {n}",
                    c.name,
                    c.bits.len()
                ),
            ));
        }
    }
    Ok(())
}

/// The channels of recordings laid end to end (`lens[i]` samples each): the union of their
/// names in order of first appearance, a recording lacking a channel contributing zeros (its
/// object was never touched). Empty when no part has channels.
pub fn concat(parts: &[(&[Channel], usize)]) -> Vec<Channel> {
    let mut names: Vec<&str> = Vec::new();
    for (chans, _) in parts {
        for c in chans.iter() {
            if !names.contains(&c.name.as_str()) {
                names.push(&c.name);
            }
        }
    }
    names
        .iter()
        .map(|&name| {
            let mut bits = Vec::new();
            for (chans, n) in parts {
                match chans.iter().find(|c| c.name == name) {
                    Some(c) => bits.extend_from_slice(&c.bits),
                    None => bits.resize(bits.len() + n, false),
                }
            }
            Channel {
                name: name.to_string(),
                bits,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ch(name: &str, bits: &[u8]) -> Channel {
        Channel {
            name: name.into(),
            bits: bits.iter().map(|&b| b == 1).collect(),
        }
    }

    #[test]
    fn check_refuses_too_many_duplicates_bad_names_and_lengths() {
        assert!(check(&[ch("cup", &[0, 1]), ch("bowl", &[1, 0])], 2).is_ok());
        let e = |c: &[Channel], n| check(c, n).unwrap_err().to_string();
        assert_eq!(
            e(&[ch("cup", &[0]), ch("cup", &[1])], 1),
            "`channels` channel \"cup\" appears more than once"
        );
        assert!(e(&[ch("a/b", &[0])], 1).contains("contains '/'"));
        assert!(e(&[ch("cup", &[0])], 2).contains("has 1 samples, `t` has 2"));
        let many: Vec<Channel> = (0..=MAX_CHANNELS)
            .map(|i| ch(&format!("c{i}"), &[0]))
            .collect();
        assert_eq!(
            e(&many, 1),
            "`channels` 33 event channels, at most 32 are allowed"
        );
    }

    #[test]
    fn concat_fills_absent_channels_with_zeros() {
        let a = [ch("cup", &[1, 0])];
        let b = [ch("bowl", &[0, 0, 1])];
        let out = concat(&[(&a, 2), (&[], 1), (&b, 3)]);
        assert_eq!(
            out,
            vec![
                ch("cup", &[1, 0, 0, 0, 0, 0]),
                ch("bowl", &[0, 0, 0, 0, 0, 1])
            ]
        );
        assert!(concat(&[(&[], 4)]).is_empty());
    }
}
