# sonomap_ingest: opening sessions (with wire/validation) and the writer thread
# that makes it durable, the mapping feed, and the frames' retention. No
# networking: the net layer calls in.
add_library(sonomap_ingest STATIC frame_retention.cpp frame_writer.cpp ingest_service.cpp map_feed.cpp map_feed_metrics.cpp)
sonomap_expose(sonomap_ingest server/ingest)
target_link_libraries(sonomap_ingest PUBLIC sonomap_storage sonomap_mapping sonomap_wire Threads::Threads)
