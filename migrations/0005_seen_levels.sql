-- What a session saw now says how loud a source would have had to be there
-- for it to hear it (MappingEngine::SeenCells, mapping/cell_key.h
-- SeenLevels): the least level, dB SPL re 1 m, over the session's looks at
-- the block. NULL: a look that could not tell a level (rows written before
-- this column, or frames without a calibrated scan): any source there would
-- count as heard, as before.
ALTER TABLE session_seen_cells ADD COLUMN least_level_db REAL;
