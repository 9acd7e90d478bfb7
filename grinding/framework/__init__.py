"""The project's glue around Drake's systems: C++ selections and memories, the callback hook.

The lowest layer beside ``grinding.config``: it imports nothing else of the
package, so every block can use it. ``selectors``: named slices of a vector
output (``AddSelectors``) and a block's memory of its own output
(``AddMemory``), both Drake C++ blocks, and a law wired with its memory
(``ExportLawWithMemory``). ``tick_time``: the time of a rate's last tick
(``TickTime``). ``callback_times``: the hook every Python callback is declared through
(``Timed``), which ``grinding-bench`` times and the tests count
(``CallbackTimes``). ``layout``: named fields of a plain vector.
"""
