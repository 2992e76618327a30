/* STM32F429ZIT6 (STM32F429I-DISC1): 2 MiB of flash in two banks of 1 MiB, 192 KiB of SRAM
   (SRAM1..3, contiguous) plus 64 KiB of CCM RAM (not used here).
   The last two 128 KiB sectors of bank 2 (sectors 22 and 23, 0x081C0000 .. 0x08200000) hold the
   learned weights (src/main.rs, STORE_START/STORE_LEN): FLASH stops before them, so the linker
   never puts code there, and flashing the firmware with probe-rs (which erases only the sectors
   it writes, unless told to erase the chip) keeps the weights. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1792K
  RAM   : ORIGIN = 0x20000000, LENGTH = 192K
}
