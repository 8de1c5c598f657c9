//! How much memory this process may still use (Linux; elsewhere nothing is known and no
//! budget is enforced unless `--max-memory` sets one): the least of
//! * `MemAvailable` of `/proc/meminfo`;
//! * the cgroup's limit less its usage (v2 `memory.max`/`memory.current`, v1
//!   `memory.limit_in_bytes`/`memory.usage_in_bytes`);
//! * the address-space and data-size limits (`ulimit -v`, `ulimit -d`, from
//!   `/proc/self/limits`) less what the process maps already (`VmSize`, `VmData`) and 72 MiB
//!   per thread for the allocator's arenas and the stacks the worker threads will map.

/// The room in bytes and which bound set it; None when nothing could be read.
pub fn available() -> Option<(u64, &'static str)> {
    let mut best: Option<(u64, &'static str)> = None;
    let mut take = |v: Option<u64>, from: &'static str| {
        if let Some(v) = v {
            if best.is_none_or(|(b, _)| v < b) {
                best = Some((v, from));
            }
        }
    };
    take(meminfo("MemAvailable:"), "free memory");
    take(cgroup(), "the cgroup's memory limit");
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64 + 1;
    let arenas = threads * (72 << 20);
    take(
        limit("Max address space")
            .map(|l| l.saturating_sub(status("VmSize:").unwrap_or(0) + arenas)),
        "the address-space limit",
    );
    take(
        limit("Max data size").map(|l| l.saturating_sub(status("VmData:").unwrap_or(0) + arenas)),
        "the data-size limit",
    );
    best
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path).ok()
}

/// A `kB` field of `/proc/meminfo`, in bytes.
fn meminfo(key: &str) -> Option<u64> {
    kb_field(&read("/proc/meminfo")?, key)
}

/// A `kB` field of `/proc/self/status`, in bytes.
fn status(key: &str) -> Option<u64> {
    kb_field(&read("/proc/self/status")?, key)
}

fn kb_field(text: &str, key: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let kb: u64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
    Some(kb * 1024)
}

/// The soft limit of a `/proc/self/limits` row (None: unlimited or unreadable).
fn limit(name: &str) -> Option<u64> {
    let text = read("/proc/self/limits")?;
    let line = text.lines().find(|l| l.starts_with(name))?;
    let t: Vec<&str> = line[name.len()..].split_whitespace().collect();
    // soft, hard, units
    t.first()?.parse().ok()
}

fn cgroup() -> Option<u64> {
    let num = |p: &str| read(p)?.trim().parse::<u64>().ok();
    let (max, cur) = match num("/sys/fs/cgroup/memory.max") {
        Some(m) => (m, num("/sys/fs/cgroup/memory.current").unwrap_or(0)),
        None => (
            num("/sys/fs/cgroup/memory/memory.limit_in_bytes")?,
            num("/sys/fs/cgroup/memory/memory.usage_in_bytes").unwrap_or(0),
        ),
    };
    // v1 writes "no limit" as a number near 2^63.
    (max < 1 << 60).then(|| max.saturating_sub(cur))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_parse() {
        assert_eq!(
            kb_field(
                "MemTotal: 10 kB\nMemAvailable:   2048 kB\n",
                "MemAvailable:"
            ),
            Some(2 << 20)
        );
        assert_eq!(kb_field("X: 1 kB", "Y:"), None);
        if cfg!(target_os = "linux") {
            let (b, _) = available().expect("Linux reports free memory");
            assert!(b > 0);
        }
    }
}
