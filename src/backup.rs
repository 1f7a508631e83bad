//! The export file of `cpmem export` and `cpmem restore`: a store's whole [`Snapshot`] as
//! JSON Lines, one record per line.
//!
//! The first line is the header (`format`, `version`, the change counter), the last one
//! (`end`) counts the records between, so a file cut anywhere, even at a line break, is
//! recognised. Records follow in a fixed order of kinds, each kind in the snapshot's
//! canonical order, and every value is written by serde from the same types whichever
//! store it came from: two exports of the same data are byte-equal.
//!
//! Reading checks the whole file before anything is written anywhere: every line parses,
//! ids are unique, references point at records in the file, and the header's version is
//! one this build reads.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::domain::{Activation, AuditEntry, RUN_PLOTS, TrainingRun};
use crate::store::backup::{
    Snapshot, StoredEpisode, StoredKey, StoredPattern, StoredPlot, StoredReward, Tombstone,
};

/// Names the file as a cpmem export.
pub const FORMAT: &str = "cpmem-export";
/// Raised whenever a record changes shape; a reader refuses versions above its own.
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    version: u32,
    change_counter: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum Line {
    Header(Header),
    Cp(StoredPattern),
    Tombstone(Tombstone),
    Audit { entry: AuditEntry },
    Key(StoredKey),
    Episode(StoredEpisode),
    Reward(StoredReward),
    Pins { cps: Vec<Uuid> },
    Run { run: TrainingRun },
    Plot(StoredPlot),
    Activation { activation: Activation },
    End { records: u64 },
}

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}, line {line}: {reason}")]
    Line {
        path: PathBuf,
        line: u64,
        reason: String,
    },
    #[error(
        "{path} is a cpmem export of format version {found}, newer than this cpmem reads \
         (up to {VERSION}): restore it with the cpmem version that wrote it, or a newer one"
    )]
    Newer { path: PathBuf, found: u32 },
}

/// Every line of `snapshot`'s file, in file order.
fn lines(s: &Snapshot) -> impl Iterator<Item = Line> + '_ {
    let header = Line::Header(Header {
        format: FORMAT.into(),
        version: VERSION,
        change_counter: s.change_counter,
    });
    let pins = (!s.pins.is_empty()).then(|| Line::Pins {
        cps: s.pins.clone(),
    });
    std::iter::once(header)
        .chain(s.patterns.iter().cloned().map(Line::Cp))
        .chain(s.tombstones.iter().cloned().map(Line::Tombstone))
        .chain(s.audit.iter().cloned().map(|entry| Line::Audit { entry }))
        .chain(s.keys.iter().cloned().map(Line::Key))
        .chain(s.episodes.iter().cloned().map(Line::Episode))
        .chain(s.rewards.iter().cloned().map(Line::Reward))
        .chain(pins)
        .chain(s.runs.iter().cloned().map(|run| Line::Run { run }))
        .chain(s.plots.iter().cloned().map(Line::Plot))
        .chain(
            s.activations
                .iter()
                .cloned()
                .map(|activation| Line::Activation { activation }),
        )
        .chain(std::iter::once(Line::End {
            records: s.records(),
        }))
}

/// Writes `snapshot` (sorted first) to `out`.
pub fn write(snapshot: &mut Snapshot, out: &mut impl Write) -> io::Result<()> {
    snapshot.sort();
    for line in lines(snapshot) {
        serde_json::to_writer(&mut *out, &line)?;
        out.write_all(b"\n")?;
    }
    out.flush()
}

/// Writes `snapshot` to `path` through a temporary file beside it, renamed into place once
/// complete and synced: an interrupted export never leaves a file at `path`.
pub fn write_file(snapshot: &mut Snapshot, path: &Path) -> Result<(), FileError> {
    let io_err = |source| FileError::Io {
        path: path.to_owned(),
        source,
    };
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let result = (|| {
        let file = File::create(&partial)?;
        let mut out = BufWriter::new(file);
        write(snapshot, &mut out)?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result.map_err(io_err)
}

/// What the first line must at least say; read loosely so that a newer version is named
/// as such even when its header grew fields.
#[derive(Deserialize)]
struct Probe {
    kind: Option<String>,
    format: Option<String>,
    version: Option<u32>,
}

/// Where each id was first seen, to name both lines of a duplicate.
struct Seen<K>(HashMap<K, u64>);

impl<K> Default for Seen<K> {
    fn default() -> Self {
        Self(HashMap::new())
    }
}

impl<K: std::hash::Hash + Eq> Seen<K> {
    fn add(&mut self, key: K, line: u64, what: impl Fn() -> String) -> Result<(), String> {
        match self.0.insert(key, line) {
            Some(first) => Err(format!("{} appears twice (first on line {first})", what())),
            None => Ok(()),
        }
    }

    fn contains(&self, key: &K) -> bool {
        self.0.contains_key(key)
    }
}

/// Reads and checks a whole export; `progress` is told the lines read so far.
pub fn read(
    path: &Path,
    input: impl io::Read,
    mut progress: impl FnMut(u64),
) -> Result<Snapshot, FileError> {
    let at = |line: u64, reason: String| FileError::Line {
        path: path.to_owned(),
        line,
        reason,
    };
    let mut reader = BufReader::new(input);
    let mut buf = Vec::new();
    let mut s = Snapshot::default();
    let mut n = 0u64;
    let mut end: Option<u64> = None;
    let mut records = 0u64;

    let mut c = Checks::default();

    loop {
        buf.clear();
        let read = reader
            .read_until(b'\n', &mut buf)
            .map_err(|source| FileError::Io {
                path: path.to_owned(),
                source,
            })?;
        if read == 0 {
            break;
        }
        n += 1;
        progress(n);
        if let Some(end_line) = end {
            return Err(at(
                n,
                format!("nothing may follow the end line (line {end_line})"),
            ));
        }
        let text = buf.strip_suffix(b"\n").unwrap_or(&buf);
        if n == 1 {
            let probe: Probe = serde_json::from_slice(text).map_err(|e| {
                at(
                    1,
                    format!("not a cpmem export: the header does not parse ({e})"),
                )
            })?;
            if probe.kind.as_deref() != Some("header") || probe.format.as_deref() != Some(FORMAT) {
                return Err(at(
                    1,
                    format!(
                        "not a cpmem export: the first line must be its header (kind \"header\", format \"{FORMAT}\")"
                    ),
                ));
            }
            match probe.version {
                Some(found) if found > VERSION => {
                    return Err(FileError::Newer {
                        path: path.to_owned(),
                        found,
                    });
                }
                Some(0) | None => return Err(at(1, "the header has no valid version".into())),
                Some(_) => {}
            }
        }
        let line: Line = serde_json::from_slice(text).map_err(|e| at(n, e.to_string()))?;
        let checked = match line {
            Line::Header(header) => {
                if n == 1 {
                    s.change_counter = header.change_counter;
                    Ok(())
                } else {
                    Err("a second header".to_owned())
                }
            }
            Line::End { records: claimed } => {
                end = Some(n);
                if claimed == records {
                    Ok(())
                } else {
                    Err(format!(
                        "the end line counts {claimed} records but {records} came before it"
                    ))
                }
            }
            record => {
                records += 1;
                c.add(record, n, &mut s)
            }
        };
        checked.map_err(|reason| at(n, reason))?;
    }
    if n == 0 {
        return Err(at(1, "the file is empty".into()));
    }
    if end.is_none() {
        return Err(at(
            n + 1,
            format!("the file ends after line {n} without its end line: it is truncated"),
        ));
    }
    for (line, run) in c.run_refs {
        if !c.runs.contains(&run) {
            return Err(at(line, format!("training run {run} is not in the file")));
        }
    }
    for (line, seq) in c.seqs {
        if seq > s.change_counter {
            return Err(at(
                line,
                format!(
                    "change_seq {seq} is above the header's change_counter {}",
                    s.change_counter
                ),
            ));
        }
    }
    for t in &s.tombstones {
        if c.cps.contains(&t.id) {
            return Err(at(
                c.tombstones.0[&t.id],
                format!("CP {} is both stored and deleted", t.id),
            ));
        }
    }
    s.sort();
    Ok(s)
}

/// What the records so far hold, to check each new one against.
#[derive(Default)]
struct Checks {
    cps: Seen<Uuid>,
    cp_nums: Seen<u32>,
    tombstones: Seen<Uuid>,
    audit: Seen<Uuid>,
    keys: Seen<Uuid>,
    hashes: Seen<String>,
    episodes: Seen<Uuid>,
    import_keys: Seen<String>,
    rewards: Seen<(String, Uuid)>,
    runs: Seen<Uuid>,
    plots: Seen<(Uuid, String)>,
    activations: Seen<Uuid>,
    pins_line: Option<u64>,
    open_activation: Option<u64>,
    /// (line, run) of plots and activations, checked once every run is known.
    run_refs: Vec<(u64, Uuid)>,
    /// (line, change_seq), checked against the header's counter.
    seqs: Vec<(u64, u64)>,
}

impl Checks {
    /// Checks one record of line `n` against the ones before it and adds it to `s`.
    fn add(&mut self, record: Line, n: u64, s: &mut Snapshot) -> Result<(), String> {
        let c = self;
        match record {
            Line::Cp(p) => {
                let id = p.cp.id;
                c.cps.add(id, n, || format!("CP {id}"))?;
                if let Some(num) = p.cp.content.cp_num {
                    c.cp_nums.add(num, n, || format!("cp_num {num}"))?;
                }
                c.seqs.push((n, p.change_seq));
                s.patterns.push(p);
            }
            Line::Tombstone(t) => {
                let id = t.id;
                c.tombstones
                    .add(id, n, || format!("the tombstone of CP {id}"))?;
                c.seqs.push((n, t.change_seq));
                s.tombstones.push(t);
            }
            Line::Audit { entry } => {
                let id = entry.id;
                c.audit.add(id, n, || format!("audit entry {id}"))?;
                s.audit.push(entry);
            }
            Line::Key(k) => {
                let id = k.key.id;
                c.keys.add(id, n, || format!("API key {id}"))?;
                c.hashes
                    .add(k.secret_hash.clone(), n, || "a key's secret hash".into())?;
                s.keys.push(k);
            }
            Line::Episode(e) => {
                let id = e.episode.id;
                c.episodes.add(id, n, || format!("episode {id}"))?;
                if let Some(key) = &e.import_key {
                    c.import_keys
                        .add(key.clone(), n, || format!("import_key {key:?}"))?;
                }
                s.episodes.push(e);
            }
            Line::Reward(r) => {
                c.rewards.add((r.state.clone(), r.cp), n, || {
                    format!("the reward of CP {} in state {:?}", r.cp, r.state)
                })?;
                s.rewards.push(r);
            }
            Line::Pins { cps } => {
                if let Some(first) = c.pins_line.replace(n) {
                    return Err(format!("the pins appear twice (first on line {first})"));
                }
                s.pins = cps;
            }
            Line::Run { run } => {
                let id = run.id;
                c.runs.add(id, n, || format!("training run {id}"))?;
                s.runs.push(run);
            }
            Line::Plot(p) => {
                if !RUN_PLOTS.contains(&p.name.as_str()) {
                    return Err(format!(
                        "plot {:?} is none of {}",
                        p.name,
                        RUN_PLOTS.join(", ")
                    ));
                }
                c.plots.add((p.run, p.name.clone()), n, || {
                    format!("plot {} of run {}", p.name, p.run)
                })?;
                c.run_refs.push((n, p.run));
                s.plots.push(p);
            }
            Line::Activation { activation } => {
                let id = activation.id;
                c.activations.add(id, n, || format!("activation {id}"))?;
                if activation.deactivated_at.is_none()
                    && let Some(first) = c.open_activation.replace(n)
                {
                    return Err(format!(
                        "a second active selection (the first is on line {first})"
                    ));
                }
                c.run_refs.push((n, activation.run_id));
                s.activations.push(activation);
            }
            Line::Header(_) | Line::End { .. } => unreachable!("handled by the caller"),
        }
        Ok(())
    }
}

/// [`read`] on the file at `path`.
pub fn read_file(path: &Path, progress: impl FnMut(u64)) -> Result<Snapshot, FileError> {
    let file = File::open(path).map_err(|source| FileError::Io {
        path: path.to_owned(),
        source,
    })?;
    read(path, file, progress)
}

/// What a snapshot holds, for messages: `209 CPs, 1 tombstone, ...`.
pub fn describe(s: &Snapshot) -> String {
    let parts: Vec<String> = [
        (s.patterns.len(), "CPs"),
        (s.tombstones.len(), "tombstones"),
        (s.audit.len(), "audit entries"),
        (s.keys.len(), "API keys"),
        (s.episodes.len(), "episodes"),
        (s.rewards.len(), "reward statistics"),
        (s.pins.len(), "pins"),
        (s.runs.len(), "training runs"),
        (s.plots.len(), "plots"),
        (s.activations.len(), "activations"),
    ]
    .into_iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!("{n} {what}"))
    .collect();
    if parts.is_empty() {
        "nothing".into()
    } else {
        parts.join(", ")
    }
}

/// The number of lines in the file at `path`, for a progress bar's length.
pub fn count_lines(path: &Path) -> io::Result<u64> {
    let mut reader = BufReader::new(File::open(path)?);
    let mut n = 0;
    let mut buf = Vec::new();
    while reader.read_until(b'\n', &mut buf)? > 0 {
        n += 1;
        buf.clear();
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Snapshot {
        let run = TrainingRun::queued(
            crate::domain::Trigger::Cli,
            "tester",
            crate::domain::RunOverrides::default(),
            crate::store::now(),
        );
        Snapshot {
            change_counter: 3,
            tombstones: vec![Tombstone {
                id: Uuid::new_v4(),
                change_seq: 3,
            }],
            rewards: vec![StoredReward {
                state: "q2".into(),
                cp: Uuid::new_v4(),
                n: 3,
                sum: 0.1 + 0.2,
            }],
            pins: vec![Uuid::new_v4()],
            plots: vec![StoredPlot {
                run: run.id,
                name: "loss.svg".into(),
                svg: "<svg/>".into(),
            }],
            runs: vec![run],
            ..Snapshot::default()
        }
    }

    fn file(s: &mut Snapshot) -> Vec<u8> {
        let mut out = Vec::new();
        write(s, &mut out).unwrap();
        out
    }

    fn read_bytes(bytes: &[u8]) -> Result<Snapshot, FileError> {
        read(Path::new("x.jsonl"), bytes, |_| {})
    }

    #[test]
    fn a_written_file_reads_back_equal() {
        let mut s = sample();
        let bytes = file(&mut s);
        assert_eq!(read_bytes(&bytes).unwrap(), s);
        assert_eq!(
            bytes.iter().filter(|b| **b == b'\n').count() as u64,
            s.records() + 2
        );
    }

    #[test]
    fn a_file_cut_at_a_line_break_is_refused_naming_the_missing_line() {
        let bytes = file(&mut sample());
        let text = String::from_utf8(bytes).unwrap();
        let kept: String = text.lines().take(3).map(|l| format!("{l}\n")).collect();
        let err = read_bytes(kept.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("line 4") && err.contains("truncated"), "{err}");
    }

    #[test]
    fn a_file_cut_inside_a_line_is_refused_naming_that_line() {
        let bytes = file(&mut sample());
        let text = String::from_utf8(bytes).unwrap();
        let third = text.lines().take(2).map(|l| l.len() + 1).sum::<usize>() + 5;
        let err = read_bytes(&text.as_bytes()[..third])
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 3:"), "{err}");
    }

    #[test]
    fn a_newer_version_is_refused_as_such() {
        let newer = format!(
            "{{\"kind\":\"header\",\"format\":\"{FORMAT}\",\"version\":{},\"extra\":1}}\n{{\"kind\":\"hologram\"}}\n",
            VERSION + 1
        );
        let err = read_bytes(newer.as_bytes()).unwrap_err();
        assert!(matches!(err, FileError::Newer { found, .. } if found == VERSION + 1));
    }

    #[test]
    fn duplicates_unknown_fields_and_dangling_runs_are_refused_with_their_line() {
        let text = String::from_utf8(file(&mut sample())).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        // The tombstone (line 2) twice.
        let doubled: String = [lines[0], lines[1], lines[1]]
            .iter()
            .chain(&lines[2..])
            .map(|l| format!("{l}\n"))
            .collect();
        let err = read_bytes(doubled.as_bytes()).unwrap_err().to_string();
        assert!(
            err.contains("line 3") && err.contains("first on line 2"),
            "{err}"
        );

        let extra = text.replacen("\"kind\":\"reward\"", "\"kind\":\"reward\",\"bonus\":1", 1);
        let err = read_bytes(extra.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("line 3") && err.contains("bonus"), "{err}");

        // The plot's run left out (and the end count adjusted).
        let without_run: String = lines
            .iter()
            .filter(|l| !l.contains("\"kind\":\"run\""))
            .map(|l| l.replace("\"records\":5", "\"records\":4") + "\n")
            .collect();
        let err = read_bytes(without_run.as_bytes()).unwrap_err().to_string();
        assert!(
            err.contains("line 5") && err.contains("is not in the file"),
            "{err}"
        );
    }
}
