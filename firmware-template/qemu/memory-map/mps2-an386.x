/* Memory layout of QEMU's mps2-an386 (Cortex-M4F, ARM's AN386 FPGA image for the MPS2 board).
   For a real board, replace with its flash and RAM (from the MCU's reference manual). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
