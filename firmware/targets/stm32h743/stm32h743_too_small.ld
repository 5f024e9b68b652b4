/* stm32h743.ld with TCMs too small for the L-NMPC: its link must fail
 * (ctest McuImage.stm32h743_overflow_fails), proof that the L-NMPC is placed
 * in TCM and that an overflow is caught. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 2048K
  ITCM  (rwx) : ORIGIN = 0x00000000, LENGTH = 4K
  DTCM  (rw)  : ORIGIN = 0x20000000, LENGTH = 4K
}
INCLUDE stm32h743_layout.ld
