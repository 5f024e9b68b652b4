/* Instruction TCM of the STM32H743: the L-NMPC's code and constants (the
 * generated model, the image's translation unit, which instantiates the
 * solver, and newlib's libm: sin, cos, tan, sqrt of the model), copied from
 * flash at reset. Two things stay in flash: the QP's interior-point fallback
 * (nmpc::OcpQpIpm, ~19 KB at -O3; it runs only when the active set fails,
 * never in the square's replay) and the recorded inputs (replay_data.cpp:
 * a flight's inputs would come from a bus). */
.text_cold : ALIGN(8)
{
  *(.text._ZN4nmpc8OcpQpIpm*)
} > FLASH

.itcm_text : ALIGN(8)
{
  _sitcm = .;
  *libl_nmpc_model.a:*(.text .text.* .rodata .rodata.*)
  *libl_nmpc_float_model.a:*(.text .text.* .rodata .rodata.*)
  *replay_image.cpp.obj(.text .text.* .rodata .rodata.*)
  *libm.a:*(.text .text.* .rodata .rodata.*)
  . = ALIGN(8);
  _eitcm = .;
} > ITCM AT > FLASH
_siitcm = LOADADDR(.itcm_text);
