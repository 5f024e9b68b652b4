/* The output sections every Cortex-M7 image has, after its board's MEMORY
 * and region aliases (firmware/targets/<board>/<board>.ld):
 *   REGION_VECTORS  vector table and start-up code (the boot address)
 *   REGION_TEXT     code that runs where it is stored (load = run address)
 *   REGION_DATA     .data (copied from REGION_TEXT), .bss, then the stack
 * and the symbols the start-up code (startup.cpp) and the images read. A
 * board's tcm_sections.ld defines .itcm_text (code copied to instruction TCM
 * at reset: _sitcm, _eitcm, load address _siitcm) or, without TCM, the three
 * symbols equal (nothing to copy). Every
 * region that overflows fails the link (ld: region `X' overflowed). */
ENTRY(Reset_Handler)

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) *startup.cpp.obj(.text .text.*) } > REGION_VECTORS

  /* The board's code copied to TCM (its tcm_sections.ld, found on the -L
   * path): after the vector table, which must stay at the boot address. */
  INCLUDE tcm_sections.ld

  .text : ALIGN(8)
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
    __preinit_array_start = .; KEEP(*(.preinit_array)) __preinit_array_end = .;
    __init_array_start = .; KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array)) __init_array_end = .;
    __fini_array_start = .; KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array)) __fini_array_end = .;
    . = ALIGN(8);
  } > REGION_TEXT
  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > REGION_TEXT

  .data : ALIGN(8)
  {
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(8);
    _edata = .;
  } > REGION_DATA AT > REGION_TEXT
  _sidata = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(8)
  {
    _sbss = .;
    *(.bss .bss.*) *(COMMON)
    . = ALIGN(8);
    _ebss = .;
  } > REGION_DATA

  /* The stack: STACK_BYTES at the end of .bss, full descending from _estack. */
  .stack (NOLOAD) : ALIGN(8)
  {
    _sstack = .;
    . += STACK_BYTES;
    _estack = .;
  } > REGION_DATA

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
