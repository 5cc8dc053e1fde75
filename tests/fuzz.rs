//! Bounded mutation fuzzing of every input aware reads from outside: recordings (and what
//! `aware info`, `eval` and `export` do with them), session logs, task files, launch files and
//! the board's line protocol. Each kind runs a fixed number of seeded cases (the same on every
//! machine, a few seconds in all), after every input in `tests/fuzz/regressions/` that once
//! crashed a reader. A case passes when the reader returns, an error or a value, without a
//! panic and within memory proportional to its input. An input that fails is written to
//! `target/tmp/fuzz-failures/`. For a longer hunt: `AWARE_FUZZ_CASES=N` runs N cases per
//! kind, `AWARE_FUZZ_FROM=I` starts at case I (no regressions), and `AWARE_FUZZ_SAVE=1`
//! writes each input to `fuzz-failures/<kind>-last.bin` before it runs (what an abort, which
//! no test survives, was reading).
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failing test may panic

mod common;
#[path = "../services/aware/processes.rs"]
mod processes;

use std::io::Cursor;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use aware_interfaces::codec;
use aware_interfaces::log::{TaskRecord, read_log};
use aware_interfaces::messages::{ButtonMsg, ScreenMsg, TaskEventMsg};
use aware_recorder::file::{Recording, parse};

/// SplitMix64: a seeded stream of its own, so the cases never depend on a crate's version.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    fn pick<'a, T>(&mut self, of: &'a [T]) -> &'a T {
        &of[self.below(of.len())]
    }
}

/// Lengths and counts that break readers: zero, the edges of each width, and more than any
/// file holds.
const INTERESTING: &[u64] = &[
    0,
    1,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
    0x1_0000_0000,
    0xefcd_ab89_6745_2301,
    i64::MAX as u64,
    u64::MAX,
];

/// Tokens that break text formats.
const TOKENS: &[&[u8]] = &[
    b"1e308",
    b"-1",
    b"18446744073709551615",
    b"99999999999999999999999",
    b"nan",
    b"inf",
    b"null",
    b"\"",
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b"=",
    b"\n",
    b"#",
    b"\xff",
    b"\xc3",
    b"\xe2\x82",
];

/// One to four random edits of `input`: bits, bytes, lengths, tokens, cuts and copies.
fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len());
        match rng.below(9) {
            0 if !v.is_empty() => v[at] ^= 1 << rng.below(8),
            1 if !v.is_empty() => v[at] = rng.next() as u8,
            2 | 3 => {
                let value = rng.pick(INTERESTING).to_le_bytes();
                let width = *rng.pick(&[1usize, 2, 4, 8]);
                for (k, b) in value[..width].iter().enumerate() {
                    if let Some(slot) = v.get_mut(at + k) {
                        *slot = *b;
                    }
                }
            }
            4 => {
                let token = rng.pick(TOKENS);
                let end = (at + rng.below(8)).min(v.len());
                v.splice(at..end, token.iter().copied());
            }
            5 => {
                let end = (at + 1 + rng.below(64)).min(v.len());
                v.drain(at..end);
            }
            6 => {
                let end = (at + 1 + rng.below(256)).min(v.len());
                let copy: Vec<u8> = v[at..end].to_vec();
                let to = rng.below(v.len());
                v.splice(to..to, copy);
            }
            7 => v.truncate(at),
            _ => v.push(rng.next() as u8),
        }
    }
    v
}

/// How many cases each kind runs.
fn cases(default: usize) -> usize {
    std::env::var("AWARE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Runs `check` on every regression input of `kind`, then on `n` mutations of `seeds`;
/// fails naming every input that panicked (each saved for a rerun).
fn fuzz(kind: &str, seeds: &[Vec<u8>], n: usize, check: impl Fn(&[u8])) {
    let started = Instant::now();
    let mut inputs: Vec<(String, Vec<u8>)> = Vec::new();
    let dir = common::repo().join("tests/fuzz/regressions");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|f| f.to_string_lossy().starts_with(&format!("{kind}-")))
        })
        .collect();
    files.sort();
    let from = std::env::var("AWARE_FUZZ_FROM")
        .ok()
        .and_then(|v| v.parse::<usize>().ok());
    if from.is_some() {
        files.clear();
    }
    let regressions = files.len();
    for f in files {
        inputs.push((f.display().to_string(), std::fs::read(&f).unwrap()));
    }
    // One stream per kind: a kind's cases do not change when another kind's do.
    let mut rng = Rng(kind
        .bytes()
        .fold(17, |h, b| h.wrapping_mul(31) ^ u64::from(b)));
    for i in 0..n {
        let seed = rng.pick(seeds).clone();
        let input = mutate(&mut rng, &seed);
        if i >= from.unwrap_or(0) {
            inputs.push((format!("{kind} case {i}"), input));
        }
    }
    let failed_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    let save = std::env::var_os("AWARE_FUZZ_SAVE").is_some();
    let mut failures = Vec::new();
    for (name, input) in &inputs {
        if save {
            std::fs::create_dir_all(&failed_dir).unwrap();
            std::fs::write(failed_dir.join(format!("{kind}-last.bin")), input).unwrap();
            std::fs::write(failed_dir.join(format!("{kind}-last.txt")), name).unwrap();
        }
        if catch_unwind(AssertUnwindSafe(|| check(input))).is_err() {
            std::fs::create_dir_all(&failed_dir).unwrap();
            let saved = failed_dir.join(format!("{}.bin", name.replace([' ', '/'], "-")));
            std::fs::write(&saved, input).unwrap();
            failures.push(format!("{name} (saved as {})", saved.display()));
        }
    }
    eprintln!(
        "fuzz {kind}: {n} cases and {regressions} regressions, {} crashes, in {:.2} s",
        failures.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{kind}: {}", failures.join("\n"));
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(common::repo().join(path)).unwrap()
}

/// Bytes a recording holds once read.
fn held(r: &Recording) -> usize {
    let messages: usize = r.messages.iter().map(|m| m.data.len() + 32).sum();
    let attachments: usize = r.attachments.iter().map(|a| a.2.len()).sum();
    let schemas: usize = r.schemas.values().map(|s| s.2.len()).sum();
    let metadata: usize = r
        .metadata
        .iter()
        .flat_map(|m| m.1.iter())
        .map(|(k, v)| k.len() + v.len())
        .sum();
    messages + attachments + schemas + metadata
}

/// The sample recording rewritten without compression and in small chunks: its inner
/// lengths are then in plain sight of the mutations.
fn uncompressed(sample: &[u8]) -> Vec<u8> {
    let r = parse(sample).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile(r.profile.clone())
        .compression(None)
        .chunk_size(Some(2048))
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for (id, ch) in r.topics() {
        let schema = w
            .add_schema(&ch.schema_name, &ch.schema_encoding, &ch.schema)
            .unwrap();
        let channel = w
            .add_channel(schema, &ch.topic, &ch.message_encoding, &ch.metadata)
            .unwrap();
        ids.insert(id, channel);
    }
    for (i, m) in r.messages.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.channel],
            sequence: i as u32,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    for (name, metadata) in &r.metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: metadata.clone(),
        })
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn recordings() {
    let sample = read("recordings/sample-session.mcap");
    let seeds = vec![uncompressed(&sample), sample];
    let out = common::tmp();
    let json = out.path().join("export.mcap");
    let count = std::cell::Cell::new(0usize);
    fuzz("recording", &seeds, cases(600), |bytes| {
        let Ok(r) = parse(bytes) else { return };
        assert!(
            held(&r) <= 16 * bytes.len() + (1 << 20),
            "{} bytes held for a file of {}",
            held(&r),
            bytes.len()
        );
        // What `aware info`, `eval` and `export` do with a recording.
        let _ = aware_recorder::report::info(&r);
        let _ = aware_recorder::episodes::session(&r);
        let _ = r.damage_report();
        count.set(count.get() + 1);
        if count.get().is_multiple_of(8) {
            let _ = aware_recorder::report::export_json(&r, &json, &mut |_| {});
        }
    });
}

#[test]
fn session_logs() {
    let sample = read("recordings/sample-session.jsonl");
    // The header and the first episode: a small seed keeps each case fast.
    let cut = sample
        .split(|&b| b == b'\n')
        .take(40)
        .flat_map(|l| l.iter().copied().chain([b'\n']))
        .collect::<Vec<u8>>();
    fuzz("log", &[cut], cases(300), |bytes| {
        let log = read_log(bytes).expect("reading from memory cannot fail");
        let lines = bytes.split(|&b| b == b'\n').count();
        assert!(log.problems.iter().all(|p| p.line <= lines.max(1)));
    });
}

#[test]
fn task_files() {
    fuzz(
        "task",
        &[read("tests/fuzz/corpus/task.json")],
        cases(400),
        |bytes| {
            let Ok(text) = aware_interfaces::text::utf8(bytes) else {
                return;
            };
            let Ok(record) = serde_json::from_str::<TaskRecord>(text) else {
                return;
            };
            if let Ok(task) = record.to_task() {
                let _ = task.to_dot("fuzz");
                let _ = task.path_length_range(task.start());
            }
        },
    );
}

#[test]
fn launch_files() {
    let seeds: Vec<Vec<u8>> = [
        "launch/sim.toml",
        "launch/lab.toml",
        "launch/low-latency.toml",
    ]
    .iter()
    .map(|f| read(f))
    .collect();
    let path = common::repo().join("launch/fuzz.toml");
    let over = aware_launcher::plan::Overrides::default();
    fuzz("launch", &seeds, cases(300), |bytes| {
        let Ok(text) = aware_interfaces::text::utf8(bytes) else {
            return;
        };
        if let Ok(plan) = aware_launcher::plan::parse(text, &path, &over, processes::PROCESSES) {
            let _ = aware_launcher::describe::describe(&plan);
            let _ = aware_launcher::describe::dot(&plan);
        }
    });
}

#[test]
fn the_line_protocol() {
    let lines = read("tests/fuzz/corpus/board.lines");
    let event = codec::encode(&TaskEventMsg::default()).unwrap();
    let screen = codec::encode(&ScreenMsg::default()).unwrap();
    let button = codec::encode(&ButtonMsg::default()).unwrap();
    fuzz(
        "lines",
        &[lines, event, screen, button],
        cases(3000),
        |bytes| {
            // In: the board's stdin, line by line (a line that is not UTF-8 is skipped).
            for line in bytes.split(|&b| b == b'\n') {
                if let Ok(line) = std::str::from_utf8(line) {
                    let _ = aware_board::parse_line(line);
                }
            }
            // Out: what a person is told of the events and screens, from whatever shared
            // memory holds, in both versions of the protocol.
            let mut view = aware_board::view::View::default();
            if let Ok(e) = codec::decode::<TaskEventMsg>(bytes)
                && let Ok(Some(u)) = view.on_event(&e)
            {
                let _ = aware_board::update_lines(&u, 1);
                let _ = aware_board::update_lines(&u, 2);
            }
            if let Ok(s) = codec::decode::<ScreenMsg>(bytes) {
                if let Ok(u) = view.on_screen(&s) {
                    let _ = aware_board::update_lines(&u, 2);
                }
                if let Ok(s) = aware_core::rules::Screen::try_from(&s) {
                    let _ = aware_board::screen_line(&s, None, 1);
                    let _ =
                        aware_board::screen_line(&s, Some(aware_core::task::EdgeId(u16::MAX)), 2);
                }
            }
            if let Ok(b) = codec::decode::<ButtonMsg>(bytes) {
                let _ = b.input();
            }
        },
    );
}
