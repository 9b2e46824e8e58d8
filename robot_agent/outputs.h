#pragma once
// What the agent's commands write for people and tools: the DoA CSV rows and
// azimuth-time plot of `doa`, and the CSV lines of `frames --csv`.

#include <cstdio>
#include <string>
#include <vector>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "robot_agent/doa/doa_pipeline.h"

namespace sonomap::agent {

// dB of a scan's value: dB SPL (re 20 uPa) for calibrated SRP, dB of the
// dimensionless value otherwise.
double ScanDb(bool calibrated, double power);

// `doa --out`: the header (t, peaks_deg, peaks_db, p0..p{N-1}) and one row per scan.
void WriteDoaCsvHeader(FILE* csv, int azimuths);
void WriteDoaCsvRow(FILE* csv, const doa::AudioScan& scan, double fs);

// `doa --plot`: rows of dB per azimuth, one per scan, as a PNG.
Status WriteDoaPlot(const std::string& path, const std::vector<std::vector<float>>& rows_db);

// `frames --csv`: the header, and one line per frame and audio scan.
const char* FramesCsvHeader();
void PrintFramesCsv(const v1::Frame& frame, int64_t start_unix_ns);

}  // namespace sonomap::agent
