/* QEMU's mps2-an386 (ARM MPS2 FPGA board, AN386 image: Cortex-M4 with FPU):
   ZBT SSRAM1 at 0x0000_0000 holds the code (4 MiB), ZBT SSRAM2/3 at
   0x2000_0000 the data (4 MiB). A real part is far smaller (a Cortex-M4F at
   168 MHz: 1 MiB flash, 192 KiB RAM); docs/firmware.md compares the image's
   sizes with it. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
