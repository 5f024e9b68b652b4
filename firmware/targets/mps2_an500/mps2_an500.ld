/* QEMU's mps2-an500 (Arm's MPS2 FPGA image AN500: a Cortex-M7 with a
 * double-precision FPU): 4 MiB of code memory at 0 (SSRAM1, where the
 * vector table is at reset), 4 MiB of RAM at 0x20000000 (SSRAM2/3). No TCM
 * (its tcm_sections.ld copies nothing). */
MEMORY
{
  CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
REGION_ALIAS("REGION_VECTORS", CODE);
REGION_ALIAS("REGION_TEXT", CODE);
REGION_ALIAS("REGION_DATA", RAM);
STACK_BYTES = 64K;
INCLUDE sections.ld
