-- Frames are stored compressed (server/storage/repository.h): payload_codec
-- 0 is a payload holding the sonomap.v1.Frame's bytes as they came (every
-- frame stored before this migration), 1 is those bytes as one zstd frame
-- (level 3). Readers decompress; nothing else about a frame changes.
ALTER TABLE frames ADD COLUMN payload_codec INTEGER NOT NULL DEFAULT 0;
