/* Memory layout of QEMU's lm3s6965evb: TI's Stellaris LM3S6965 (Cortex-M3). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
