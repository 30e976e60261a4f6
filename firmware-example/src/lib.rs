//! Pieces shared by the firmware binaries: the embedded files, machine-readable output over
//! semihosting, and stack painting.
#![no_std]

use core::fmt;

use cortex_m_semihosting::{debug, hprintln};

/// Sizes computed by `build.rs` from the embedded files.
pub mod sizes {
    include!(concat!(env!("OUT_DIR"), "/sizes.rs"));
}

/// Raises the alignment of what it wraps: `include_bytes!` only guarantees 1, the family file's blob
/// needs 4 (the file keeps it 16-aligned relative to its start).
#[repr(C, align(16))]
pub struct Aligned<T: ?Sized>(pub T);

/// Embeds a file from `OUT_DIR` 16-byte aligned in flash (`.rodata`).
#[macro_export]
macro_rules! embed {
    ($name:literal) => {{
        static FILE: &$crate::Aligned<[u8]> = &$crate::Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/", $name)));
        &FILE.0
    }};
}

/// f32 values printed as the hex of their bits: exact, and cheap in flash (no float formatting).
pub struct Bits<'a>(pub &'a [f32]);

impl fmt::Display for Bits<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{:08x}", v.to_bits())?;
        }
        Ok(())
    }
}

/// Ends the program with QEMU's (or the debugger's) exit status.
pub fn exit(success: bool) -> ! {
    debug::exit(if success { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    #[allow(clippy::empty_loop)]
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("panic: {}", info);
    exit(false)
}

/// Stack painting: fill the free stack with a pattern, later find how deep it was overwritten.
pub mod stack {
    const PATTERN: u32 = 0xDEAD_BEEF;

    unsafe extern "C" {
        // From cortex-m-rt's link.x: the first free byte after .bss/.uninit, and the initial SP.
        static mut __sheap: u32;
        static mut _stack_start: u32;
    }

    fn bounds() -> (*mut u32, *mut u32) {
        (core::ptr::addr_of_mut!(__sheap), core::ptr::addr_of_mut!(_stack_start))
    }

    /// Paints from the end of static RAM up to 256 bytes below the current stack pointer.
    #[inline(never)]
    pub fn paint() {
        let (bottom, _) = bounds();
        let limit = (cortex_m::register::msp::read() as usize - 256) as *mut u32;
        let mut p = bottom;
        while p < limit {
            // SAFETY: [bottom, limit) is RAM between the statics and the live stack (256 bytes of
            // margin below this frame); nothing else uses it in these single-threaded programs.
            unsafe {
                core::ptr::write_volatile(p, PATTERN);
                p = p.add(1);
            }
        }
    }

    /// Bytes of stack used since [`paint`]: distance from the top to the deepest overwritten word.
    pub fn high_water() -> usize {
        let (bottom, top) = bounds();
        let mut p = bottom;
        // SAFETY: reads stay within [bottom, top), the RAM between the statics and the stack top.
        while p < top && unsafe { core::ptr::read_volatile(p) } == PATTERN {
            p = unsafe { p.add(1) };
        }
        top as usize - p as usize
    }
}
