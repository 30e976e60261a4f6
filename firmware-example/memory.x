/* QEMU mps2-an386: 4 MiB SSRAM1 at 0x0 used as flash, 4 MiB SSRAM2/3 at 0x2000_0000 as RAM.
   On a real board use its datasheet's flash and RAM (e.g. STM32F411: 512K at 0x0800_0000, 128K). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
