//! QEMU's `mps2-an386` (ARM MPS2 with the AN386 image: a Cortex-M4 with
//! FPU) as the firmware's hardware: UART0 of the CMSDK APB UARTs, bound by
//! QEMU to a host socket with `-serial`, and SysTick.
//!
//! Register map: ARM Cortex-M System Design Kit Technical Reference Manual
//! (DDI 0479), "APB UART"; the base address and the interrupt numbers are
//! QEMU's `hw/arm/mps2.c` for AN385/AN386 (UART0 at 0x4000_4000, its RX
//! interrupt is IRQ 0).
use crate::hw::{SerialPort, StepTimer};

const UART0: usize = 0x4000_4000;
const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;
/// NVIC: set-enable and clear-pending of IRQs 0-31.
const NVIC_ISER0: usize = 0xE000_E100;
const NVIC_ICPR0: usize = 0xE000_E280;
const UART0_RX_IRQ: u32 = 0;

fn write_reg(addr: usize, v: u32) {
    // SAFETY: a device register of the MPS2 memory map, 4-byte aligned.
    unsafe { core::ptr::write_volatile(addr as *mut u32, v) }
}

fn read_reg(addr: usize) -> u32 {
    // SAFETY: as in `write_reg`.
    unsafe { core::ptr::read_volatile(addr as *const u32) }
}

/// UART0, with its RX interrupt enabled at the NVIC so that a byte's
/// arrival wakes the core from `wfi` (the firmware runs with interrupts
/// masked and takes the work in its main loop).
pub struct Uart0;

impl Uart0 {
    /// Enables the transmitter, the receiver and the RX interrupt. The baud
    /// divider is QEMU's smallest (16): the emulated UART does not pace
    /// bytes by it.
    pub fn init() -> Self {
        write_reg(UART0 + BAUDDIV, 16);
        write_reg(UART0 + CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
        write_reg(NVIC_ISER0, 1 << UART0_RX_IRQ);
        Self
    }

    /// Clears the RX interrupt at the UART and at the NVIC: call before
    /// draining the receiver, so that a byte arriving after the drain pends
    /// it again and wakes the next `wfi`.
    pub fn clear_rx_interrupt(&mut self) {
        write_reg(UART0 + INTCLEAR, INT_RX);
        write_reg(NVIC_ICPR0, 1 << UART0_RX_IRQ);
    }
}

impl SerialPort for Uart0 {
    fn read(&mut self) -> Option<u8> {
        (read_reg(UART0 + STATE) & STATE_RX_FULL != 0).then(|| read_reg(UART0 + DATA) as u8)
    }

    fn write(&mut self, byte: u8) {
        while read_reg(UART0 + STATE) & STATE_TX_FULL != 0 {}
        write_reg(UART0 + DATA, byte as u32);
    }
}

/// SysTick free-running on the core clock, 24 bits.
pub struct SysTick {
    _st: cortex_m::peripheral::SYST,
}

impl SysTick {
    /// Starts SysTick counting down from 2^24 - 1, without its interrupt.
    pub fn start(mut st: cortex_m::peripheral::SYST) -> Self {
        st.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
        st.set_reload(0x00FF_FFFF);
        st.clear_current();
        st.enable_counter();
        Self { _st: st }
    }
}

impl StepTimer for SysTick {
    fn now(&self) -> u32 {
        cortex_m::peripheral::SYST::get_current()
    }

    fn period(&self) -> u32 {
        0x0100_0000
    }
}
