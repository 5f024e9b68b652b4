/* STM32H743 (RM0433): 2 MiB of flash at 0x08000000 (the boot address), 64 KiB
 * of instruction TCM at 0, 128 KiB of data TCM at 0x20000000, zero wait
 * states at 480 MHz. The L-NMPC's code and constants run from ITCM, its
 * solver, .data, .bss and the stack live in DTCM; the link fails if they do
 * not fit (region `ITCM' / `DTCM' overflowed). A link-only build: no board
 * support (clocks, caches, peripherals) beyond the core's start-up. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 2048K
  ITCM  (rwx) : ORIGIN = 0x00000000, LENGTH = 64K
  DTCM  (rw)  : ORIGIN = 0x20000000, LENGTH = 128K
}
INCLUDE stm32h743_layout.ld
