/* STM32G474RE in dual-bank mode (option bit DBANK = 1): the code in bank 1's 256 KiB; bank 2
   (0x08040000) holds the parameter store (src/main.rs, Bank2), so that erasing a store page
   never stalls the code's fetches. SRAM1 80 KiB + SRAM2 16 KiB contiguous. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 96K
}
