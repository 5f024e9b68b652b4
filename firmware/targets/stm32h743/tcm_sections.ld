/* Instruction TCM of the STM32H743: the L-NMPC's code and constants (the
 * generated model, the image's translation unit, which instantiates the
 * solver, and newlib's libm: sin, cos, tan, sqrt of the model), copied from
 * flash at reset. The recorded inputs (replay_data.cpp) stay in flash, as a
 * flight's inputs would come from a bus. */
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
