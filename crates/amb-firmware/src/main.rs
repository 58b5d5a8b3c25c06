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

use core::panic::PanicInfo;
use cortex_m_rt::entry;

#[entry]
fn main() -> ! {
    let cp = cortex_m::Peripherals::take().expect("taken once, at reset");
    cortex_m::interrupt::disable();
    let timer = mps2::SysTick::start(cp.SYST);
    let mut fw = app::Firmware::new(mps2::Uart0::init(), timer);
    loop {
        fw.port().clear_rx_interrupt();
        fw.poll();
        cortex_m::asm::wfi();
    }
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
