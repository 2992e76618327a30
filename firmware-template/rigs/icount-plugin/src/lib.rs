//! # adaptrack-icount-plugin
//!
//! A QEMU TCG plugin (plugin API v1, as in Debian 12's QEMU 7.2) that counts, exactly, the guest
//! instructions executed between two marker functions of a firmware, once per pass:
//!
//! ```text
//! qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
//!   -semihosting-config enable=on,target=native \
//!   -plugin file=libadaptrack_icount_plugin.so,elf=FIRMWARE.elf,out=COUNTS.txt \
//!   -kernel FIRMWARE.elf
//! ```
//!
//! Arguments (`key=value`, after `file=`):
//! - `elf=PATH` (required): the firmware ELF, whose symbol table gives the markers' addresses;
//! - `out=PATH` (required): where the counts go, written when QEMU exits;
//! - `begin=SYMBOL`, `end=SYMBOL`: the markers (default `adaptrack_tick_begin` and
//!   `adaptrack_tick_end`, `#[no_mangle]` functions in the firmware);
//! - `profile=PATH` (optional): also count executions per instruction address inside regions and
//!   write `address count` lines, for finding where a tick's instructions go (match the addresses
//!   with `llvm-objdump -d -l`); `regions=FIRST-LAST` (optional, with `profile=`) limits it to the
//!   regions numbered FIRST to LAST (from 0, inclusive). Profiling uses a callback per executed
//!   instruction: slower, and it does not change the counts.
//!
//! Every executed guest instruction adds one to a counter (an inline add, no callback); the first
//! instruction of each marker has a callback that reads the counter. A region is one call of the
//! begin marker followed by one call of the end marker; its count is the number of instructions
//! executed from the begin marker's first instruction up to the end marker's first instruction
//! (one boundary included, the other not). The output file holds one decimal count per line, in
//! execution order, after `#` comment lines giving the markers' addresses; a begin without an end
//! (or the reverse) is reported on a `# error` line. QEMU's translation is deterministic, so the
//! counts repeat exactly run to run.
//!
//! Counts are instructions, not cycles: QEMU models no pipeline, wait states or FPU latencies.

use std::collections::HashMap;
use std::ffi::{CStr, c_char, c_int, c_uint, c_void};
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use qemu_plugin_sys::{
    QEMU_PLUGIN_VERSION, qemu_info_t, qemu_plugin_cb_flags, qemu_plugin_id_t, qemu_plugin_insn_vaddr,
    qemu_plugin_op, qemu_plugin_register_atexit_cb, qemu_plugin_register_vcpu_insn_exec_cb,
    qemu_plugin_register_vcpu_insn_exec_inline, qemu_plugin_register_vcpu_tb_trans_cb, qemu_plugin_tb,
    qemu_plugin_tb_get_insn, qemu_plugin_tb_n_insns,
};

/// The plugin API version this plugin was built for (QEMU refuses a mismatch).
#[unsafe(no_mangle)]
pub static qemu_plugin_version: c_int = QEMU_PLUGIN_VERSION as c_int;

/// Default symbol of the begin marker.
pub const DEFAULT_BEGIN: &str = "adaptrack_tick_begin";
/// Default symbol of the end marker.
pub const DEFAULT_END: &str = "adaptrack_tick_end";

/// Instructions executed so far (single vCPU; QEMU's inline add writes it from generated code).
static EXECUTED: AtomicU64 = AtomicU64::new(0);

/// What the plugin has measured, behind a lock (callbacks run on the vCPU thread; the exit
/// callback on the main thread).
struct State {
    begin: u64,
    end: u64,
    out: String,
    /// Counter value at the last begin marker, if a region is open.
    open: Option<u64>,
    counts: Vec<u64>,
    errors: Vec<String>,
    /// With `profile=`: the output path and one counter per instruction address (boxed, so that
    /// the addresses handed to QEMU's inline ops stay put).
    profile: Option<(String, HashMap<u64, Box<AtomicU64>>)>,
    /// The regions profiled (by number, inclusive).
    profiled: (u64, u64),
}

/// True while a profiled region is open (read by the per-instruction profiling callback).
static PROFILING: AtomicBool = AtomicBool::new(false);

static STATE: Mutex<Option<State>> = Mutex::new(None);

/// The address of the ELF symbol `name` (the Thumb bit cleared), from a 32-bit little-endian ELF.
pub fn symbol_address(elf: &[u8], name: &str) -> Result<u64, String> {
    let u16_at = |o: usize| -> Result<u16, String> {
        elf.get(o..o + 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .ok_or_else(|| format!("ELF truncated at {o:#x}"))
    };
    let u32_at = |o: usize| -> Result<u32, String> {
        elf.get(o..o + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| format!("ELF truncated at {o:#x}"))
    };
    if elf.get(0..6) != Some(&[0x7f, b'E', b'L', b'F', 1, 1]) {
        return Err("not a 32-bit little-endian ELF file".into());
    }
    let shoff = u32_at(0x20)? as usize;
    let shentsize = u16_at(0x2e)? as usize;
    let shnum = u16_at(0x30)? as usize;
    let section = |i: usize| shoff + i * shentsize;
    for i in 0..shnum {
        let sh = section(i);
        if u32_at(sh + 4)? != 2 {
            continue; // not SHT_SYMTAB
        }
        let (symoff, symsize, entsize) =
            (u32_at(sh + 16)? as usize, u32_at(sh + 20)? as usize, u32_at(sh + 36)? as usize);
        let strtab = section(u32_at(sh + 24)? as usize);
        let (stroff, strsize) = (u32_at(strtab + 16)? as usize, u32_at(strtab + 20)? as usize);
        let strings = elf.get(stroff..stroff + strsize).ok_or("string table out of range")?;
        for s in (symoff..symoff + symsize).step_by(entsize.max(16)) {
            let name_at = u32_at(s)? as usize;
            let sym_name = strings
                .get(name_at..)
                .and_then(|rest| CStr::from_bytes_until_nul(rest).ok())
                .map(CStr::to_bytes);
            if sym_name == Some(name.as_bytes()) {
                return Ok(u64::from(u32_at(s + 4)? & !1));
            }
        }
    }
    Err(format!("symbol `{name}` not found in the ELF symbol table"))
}

/// The plugin's arguments.
#[derive(Debug, PartialEq)]
struct Args {
    elf: String,
    out: String,
    begin: String,
    end: String,
    profile: Option<String>,
    regions: (u64, u64),
}

/// Parses the `key=value` arguments.
fn parse_args(args: &[String]) -> Result<Args, String> {
    let (mut elf, mut out, mut profile) = (None, None, None);
    let mut regions = (0, u64::MAX);
    let (mut begin, mut end) = (DEFAULT_BEGIN.to_owned(), DEFAULT_END.to_owned());
    for arg in args {
        match arg.split_once('=') {
            Some(("elf", v)) => elf = Some(v.to_owned()),
            Some(("out", v)) => out = Some(v.to_owned()),
            Some(("begin", v)) => begin = v.to_owned(),
            Some(("end", v)) => end = v.to_owned(),
            Some(("profile", v)) => profile = Some(v.to_owned()),
            Some(("regions", v)) => {
                let range = v.split_once('-').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)));
                regions = range.ok_or_else(|| format!("regions={v}: expected FIRST-LAST"))?;
            }
            _ => {
                return Err(format!(
                    "unknown argument `{arg}` (expected elf=, out=, begin=, end=, profile=, regions=)"
                ));
            }
        }
    }
    let elf = elf.ok_or("missing elf=PATH")?;
    Ok(Args { elf, out: out.ok_or("missing out=PATH")?, begin, end, profile, regions })
}

fn install(args: &[String]) -> Result<State, String> {
    let Args { elf: elf_path, out, begin: begin_sym, end: end_sym, profile, regions } = parse_args(args)?;
    let elf = std::fs::read(&elf_path).map_err(|e| format!("cannot read {elf_path}: {e}"))?;
    let begin = symbol_address(&elf, &begin_sym)?;
    let end = symbol_address(&elf, &end_sym)?;
    if begin == end {
        return Err(format!("`{begin_sym}` and `{end_sym}` have the same address {begin:#x} (merged?)"));
    }
    std::fs::write(&out, "").map_err(|e| format!("cannot write {out}: {e}"))?;
    Ok(State {
        begin,
        end,
        out,
        open: None,
        counts: Vec::with_capacity(1 << 16),
        errors: Vec::new(),
        profile: profile.map(|path| (path, HashMap::new())),
        profiled: regions,
    })
}

const BEGIN_TAG: usize = 1;
const END_TAG: usize = 2;

unsafe extern "C" fn on_marker(_vcpu: c_uint, userdata: *mut c_void) {
    let now = EXECUTED.load(Ordering::Relaxed);
    let Ok(mut guard) = STATE.lock() else { return };
    let Some(state) = guard.as_mut() else { return };
    match userdata as usize {
        BEGIN_TAG => {
            let n = state.counts.len() as u64;
            let profiled = state.profile.is_some() && (state.profiled.0..=state.profiled.1).contains(&n);
            PROFILING.store(profiled, Ordering::Relaxed);
            if state.open.replace(now).is_some() {
                let n = state.counts.len();
                state.errors.push(format!("begin marker again inside region {n}"));
            }
        }
        _ => {
            PROFILING.store(false, Ordering::Relaxed);
            match state.open.take() {
                Some(start) => state.counts.push(now - start),
                None => {
                    let n = state.counts.len();
                    state.errors.push(format!("end marker outside a region (after region {n})"));
                }
            }
        }
    }
}

unsafe extern "C" fn on_profiled(_vcpu: c_uint, userdata: *mut c_void) {
    if PROFILING.load(Ordering::Relaxed) {
        // SAFETY: `userdata` is a counter boxed in the plugin's state, never freed while QEMU runs.
        let counter = unsafe { &*userdata.cast::<AtomicU64>() };
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe extern "C" fn on_translate(_id: qemu_plugin_id_t, tb: *mut qemu_plugin_tb) {
    let Ok(mut guard) = STATE.lock() else { return };
    let Some(state) = guard.as_mut() else { return };
    let (begin, end) = (state.begin, state.end);
    // SAFETY: `tb` is the translation block QEMU hands to this callback; its instructions are valid
    // for the duration of the callback, and the counter outlives QEMU (a static).
    unsafe {
        for i in 0..qemu_plugin_tb_n_insns(tb) {
            let insn = qemu_plugin_tb_get_insn(tb, i);
            qemu_plugin_register_vcpu_insn_exec_inline(
                insn,
                qemu_plugin_op::QEMU_PLUGIN_INLINE_ADD_U64,
                EXECUTED.as_ptr().cast(),
                1,
            );
            let vaddr = qemu_plugin_insn_vaddr(insn);
            if let Some((_, per_address)) = state.profile.as_mut() {
                let counter = per_address.entry(vaddr).or_insert_with(|| Box::new(AtomicU64::new(0)));
                let counter: *const AtomicU64 = &**counter;
                qemu_plugin_register_vcpu_insn_exec_cb(
                    insn,
                    Some(on_profiled),
                    qemu_plugin_cb_flags::QEMU_PLUGIN_CB_NO_REGS,
                    counter.cast_mut().cast(),
                );
            }
            let tag = if vaddr == begin {
                BEGIN_TAG
            } else if vaddr == end {
                END_TAG
            } else {
                continue;
            };
            qemu_plugin_register_vcpu_insn_exec_cb(
                insn,
                Some(on_marker),
                qemu_plugin_cb_flags::QEMU_PLUGIN_CB_NO_REGS,
                tag as *mut c_void,
            );
        }
    }
}

unsafe extern "C" fn on_exit(_id: qemu_plugin_id_t, _userdata: *mut c_void) {
    let Ok(guard) = STATE.lock() else { return };
    let Some(state) = guard.as_ref() else { return };
    let mut text = String::with_capacity(state.counts.len() * 8 + 256);
    let _ = writeln!(text, "# adaptrack icount plugin: begin {:#x}, end {:#x}", state.begin, state.end);
    let _ = writeln!(text, "# regions {}, instructions executed in all {}", state.counts.len(), {
        EXECUTED.load(Ordering::Relaxed)
    });
    if state.open.is_some() {
        let _ = writeln!(text, "# error: the last region has no end");
    }
    for e in &state.errors {
        let _ = writeln!(text, "# error: {e}");
    }
    for c in &state.counts {
        let _ = writeln!(text, "{c}");
    }
    if let Err(e) = std::fs::write(&state.out, text) {
        eprintln!("adaptrack icount plugin: cannot write {}: {e}", state.out);
    }
    if let Some((path, per_address)) = &state.profile {
        let mut rows: Vec<(u64, u64)> = per_address
            .iter()
            .map(|(a, c)| (*a, c.load(Ordering::Relaxed)))
            .filter(|(_, c)| *c > 0)
            .collect();
        rows.sort_unstable();
        let mut text = String::with_capacity(rows.len() * 24);
        for (a, c) in rows {
            let _ = writeln!(text, "{a:#010x} {c}");
        }
        if let Err(e) = std::fs::write(path, text) {
            eprintln!("adaptrack icount plugin: cannot write {path}: {e}");
        }
    }
}

/// The plugin's entry point, called by QEMU when it loads the plugin.
///
/// # Safety
/// Called by QEMU with a valid `info` and `argc` NUL-terminated strings in `argv`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn qemu_plugin_install(
    id: qemu_plugin_id_t,
    _info: *const qemu_info_t,
    argc: c_int,
    argv: *mut *mut c_char,
) -> c_int {
    let args: Vec<String> = (0..usize::try_from(argc).unwrap_or(0))
        .map(|i| {
            // SAFETY: QEMU passes `argc` valid C strings.
            unsafe { CStr::from_ptr(*argv.add(i)) }.to_string_lossy().into_owned()
        })
        .collect();
    match install(&args) {
        Ok(state) => {
            if let Ok(mut guard) = STATE.lock() {
                *guard = Some(state);
            }
            // SAFETY: registering callbacks with QEMU's API, from the install function, as documented.
            unsafe {
                qemu_plugin_register_vcpu_tb_trans_cb(id, Some(on_translate));
                qemu_plugin_register_atexit_cb(id, Some(on_exit), std::ptr::null_mut());
            }
            0
        }
        Err(e) => {
            eprintln!("adaptrack icount plugin: {e}");
            -1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal ELF32 LE with a symbol table holding `a` at 0x101 and `bb` at 0x200.
    fn tiny_elf() -> Vec<u8> {
        let mut strtab = b"\0a\0bb\0".to_vec();
        let mut symtab = vec![0u8; 16]; // null symbol
        for (name, value) in [(1u32, 0x101u32), (3, 0x200)] {
            symtab.extend_from_slice(&name.to_le_bytes());
            symtab.extend_from_slice(&value.to_le_bytes());
            symtab.extend_from_slice(&[0; 8]);
        }
        let mut elf = vec![0u8; 52];
        elf[..6].copy_from_slice(&[0x7f, b'E', b'L', b'F', 1, 1]);
        let symoff = elf.len();
        elf.append(&mut symtab);
        let stroff = elf.len();
        let strlen = strtab.len();
        elf.append(&mut strtab);
        let shoff = elf.len();
        elf[0x20..0x24].copy_from_slice(&(shoff as u32).to_le_bytes());
        elf[0x2e..0x30].copy_from_slice(&40u16.to_le_bytes());
        elf[0x30..0x32].copy_from_slice(&3u16.to_le_bytes());
        let mut sh = |ty: u32, off: usize, size: usize, link: u32, entsize: u32| {
            let mut h = vec![0u8; 40];
            h[4..8].copy_from_slice(&ty.to_le_bytes());
            h[16..20].copy_from_slice(&(off as u32).to_le_bytes());
            h[20..24].copy_from_slice(&(size as u32).to_le_bytes());
            h[24..28].copy_from_slice(&link.to_le_bytes());
            h[36..40].copy_from_slice(&entsize.to_le_bytes());
            elf.extend_from_slice(&h);
        };
        sh(0, 0, 0, 0, 0);
        sh(2, symoff, 48, 2, 16);
        sh(3, stroff, strlen, 0, 0);
        elf
    }

    #[test]
    fn finds_symbols_and_clears_the_thumb_bit() {
        let elf = tiny_elf();
        assert_eq!(symbol_address(&elf, "a"), Ok(0x100));
        assert_eq!(symbol_address(&elf, "bb"), Ok(0x200));
        assert!(symbol_address(&elf, "b").is_err());
        assert!(symbol_address(b"not an elf", "a").is_err());
    }

    #[test]
    fn arguments() {
        let args = ["elf=/x.elf".to_owned(), "out=/c.txt".to_owned(), "begin=go".to_owned()];
        let parsed = parse_args(&args).unwrap();
        let expected = Args {
            elf: "/x.elf".into(),
            out: "/c.txt".into(),
            begin: "go".into(),
            end: DEFAULT_END.into(),
            profile: None,
            regions: (0, u64::MAX),
        };
        assert_eq!(parsed, expected);
        assert!(parse_args(&["elf=/x".to_owned()]).is_err());
        assert!(parse_args(&["bogus".to_owned()]).is_err());
        let args =
            ["elf=/x".to_owned(), "out=/c".to_owned(), "profile=/p".to_owned(), "regions=4-9".to_owned()];
        assert_eq!(parse_args(&args).unwrap().regions, (4, 9));
    }
}
