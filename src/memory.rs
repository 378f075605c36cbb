//! The process's resident memory, for `progress.csv`, the progress bar, `critic bench` and the
//! memory regression test.

/// The process's resident set size in bytes now (Linux: `/proc/self/statm`); `None` where the
/// platform cannot tell.
pub fn resident_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * page_size()?)
}

/// The largest resident set size the process has had, in bytes (Linux: `VmHWM` of
/// `/proc/self/status`); `None` where the platform cannot tell.
pub fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Bytes as mebibytes, for display.
pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

fn page_size() -> Option<u64> {
    // SAFETY: sysconf only reads a system setting.
    let size = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    (size > 0).then_some(size as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_os = "linux")]
    #[test]
    fn resident_memory_sees_an_allocation_touched() {
        let before = resident_bytes().unwrap();
        let block = vec![1u8; 64 << 20];
        let during = resident_bytes().unwrap();
        assert!(during >= before + (48 << 20), "{before} -> {during}");
        assert!(peak_resident_bytes().unwrap() >= during);
        drop(std::hint::black_box(block));
    }
}
