//! The AMB controller as Cortex-M firmware (thumbv7em-none-eabihf): the
//! single-precision controller core of `amb-control`, the E2E-protected
//! frames of `amb-signals` over a UART, on QEMU's `mps2-an386`
//! (Cortex-M4F) for processor-in-the-loop runs (`amb hil --link pil`).
//!
//! The core sleeps in `wfi` with interrupts masked; the UART's RX
//! interrupt wakes it when a byte arrives, and the main loop reads the
//! bytes, assembles the packet and answers a sample at once: the loop is
//! paced by the plant's samples, as an RX interrupt starts the
//! computation on a drive (docs/firmware.md).
#![no_std]
#![no_main]

mod app;
mod hw;
mod mps2;
mod uart_link;

use core::panic::PanicInfo;
use core::sync::atomic::{AtomicUsize, Ordering};

use amb_signals::serial::CALIB_INSTRUCTIONS;
use cortex_m_rt::entry;

use hw::StepTimer;

#[entry]
fn main() -> ! {
    let cp = cortex_m::Peripherals::take().expect("taken once, at reset");
    cortex_m::interrupt::disable();
    paint_stack();
    let timer = mps2::SysTick::start(cp.SYST);
    let boot = app::BootFigures {
        calib_ticks: calibrate(&timer),
    };
    let link = uart_link::UartLink::new(mps2::Uart0::init());
    let mut fw = app::Firmware::new(link, timer, boot, stack_peak);
    loop {
        fw.link().port().clear_rx_interrupt();
        fw.poll();
        cortex_m::asm::wfi();
    }
}

/// Timer counts of [`CALIB_INSTRUCTIONS`] instructions: a loop of `subs`
/// and `bne`, two instructions per pass. Under QEMU's `-icount shift=0`
/// (one instruction per nanosecond of the guest's clock) it gives the
/// instructions per SysTick count; on a real part, the cycles per
/// instruction of that loop.
fn calibrate(t: &impl StepTimer) -> u32 {
    let t0 = t.now();
    // SAFETY: a register-only loop; no memory, no flags used after it.
    unsafe {
        core::arch::asm!(
            "1:",
            "subs {n}, {n}, #1",
            "bne 1b",
            n = inout(reg) CALIB_INSTRUCTIONS / 2 => _,
            options(nomem, nostack),
        );
    }
    t.elapsed(t0, t.now())
}

/// Bytes of stack painted below `main`'s frame at boot.
const PAINT_BYTES: usize = 64 * 1024;
/// The paint.
const PAINT: u32 = 0xA5A5_A5A5;
/// The lowest painted address (0 before painting).
static PAINT_BOTTOM: AtomicUsize = AtomicUsize::new(0);

extern "C" {
    /// The top of the stack (cortex-m-rt's link.x: the end of RAM).
    static _stack_start: u32;
}

/// Paints [`PAINT_BYTES`] of stack below the current frame, so that
/// [`stack_peak`] can tell how deep the stack went.
#[inline(never)]
fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    // Leave this function's own frame (and some) alone.
    let top = (sp - 256) & !3;
    let bottom = top - PAINT_BYTES;
    for a in (bottom..top).step_by(4) {
        // SAFETY: free stack below the live frames, inside RAM.
        unsafe { core::ptr::write_volatile(a as *mut u32, PAINT) };
    }
    PAINT_BOTTOM.store(bottom, Ordering::Relaxed);
}

/// The deepest the stack has gone since [`paint_stack`], bytes from its
/// top: the first word from the bottom that is no longer paint.
fn stack_peak() -> u32 {
    let bottom = PAINT_BOTTOM.load(Ordering::Relaxed);
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut a = bottom;
    // SAFETY: painted RAM, read word by word.
    while a < top && unsafe { core::ptr::read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    (top - a) as u32
}

/// A panic stops the core; the plant's watchdog sees the silence and turns
/// the amplifiers off, as for a crashed controller process.
#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    cortex_m::interrupt::disable();
    loop {
        cortex_m::asm::wfi();
    }
}
