//! The fuzz targets' short, deterministic run, part of `./scripts/test`:
//! every committed corpus input (`fuzz/corpus/<target>/`) through its
//! target's body, then seeded random mutations of each (4000 per target) (bytes changed,
//! inserted, removed, the file cut). A body must return: a panic fails the
//! test, an abort or a hang ends it. Deep, coverage-guided runs are
//! `scripts/fuzz` (cargo fuzz, libFuzzer).

use hitter_tests::fuzz_bodies::TARGETS;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;

/// The largest allocation any body may make from these small inputs. Above
/// it the allocation fails and the test binary aborts ("memory allocation of
/// N bytes failed"), as libFuzzer's -rss_limit_mb does in `scripts/fuzz`: a
/// decoder that reserves what a header claims is caught here too (the
/// corpus's `regression-oom-declared-string` asked mcap for 3 GB).
const ALLOCATION_CAP: usize = 256 << 20;

struct Capped;

// SAFETY: every call is forwarded unchanged to the system allocator, except
// that an allocation above the cap returns null, which the GlobalAlloc
// contract allows (allocation failure).
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_CAP {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr came from System.alloc with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > ALLOCATION_CAP {
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Capped = Capped;

/// Mutations per target, spread over its corpus inputs (at least 20 each):
/// a few seconds for all targets in a debug build.
const MUTATIONS_PER_TARGET: usize = 4000;

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

/// xorshift64: the same mutations on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(out.len() + 1);
        match rng.below(5) {
            0 if !out.is_empty() => {
                let i = at.min(out.len() - 1);
                out[i] = rng.next() as u8;
            }
            1 => out.insert(at, rng.next() as u8),
            2 if at < out.len() => {
                out.remove(at);
            }
            3 => out.truncate(at),
            _ => {
                // A run of interesting bytes: digits, separators, huge numbers.
                let pieces: [&[u8]; 6] = [b"1e308", b"-1", b",", b"\n", b"nan", &[0xff; 8]];
                let piece = pieces[rng.below(pieces.len())];
                let at = at.min(out.len());
                out.splice(at..at, piece.iter().copied());
            }
        }
    }
    out
}

#[test]
fn every_corpus_input_and_its_mutations_are_survived() {
    let mut rng = Rng(0x5eed_f022_0000_0023);
    for (target, body) in TARGETS {
        let inputs = corpus(target);
        assert!(!inputs.is_empty(), "fuzz/corpus/{target} is empty");
        let each = (MUTATIONS_PER_TARGET / inputs.len()).max(20);
        for (_, bytes) in &inputs {
            body(bytes);
            for _ in 0..each {
                let m = mutate(&mut rng, bytes);
                body(&m);
            }
        }
        eprintln!("{target}: {} inputs, {each} mutations each", inputs.len());
    }
}
