// Video files made by an ffmpeg child process: raw RGB24 frames go down a socket to its
// stdin, it encodes H.264 (libx264, yuv420p; MPEG-4 part 2 when the ffmpeg build lacks
// libx264) and, when a WAV file is given, muxes it as AAC, cut to the shorter of the two
// streams (-shortest) so that sound and pictures start together and end together.
//
// ffmpeg is started with an argument vector (posix_spawnp, no shell), writes to a temporary
// file beside the output and the file is renamed into place only when ffmpeg exited with 0,
// so a failure or an abandoned writer leaves no partial file. The writer never changes the
// process's signal dispositions (it sends with MSG_NOSIGNAL; a dead ffmpeg is an error, not
// a SIGPIPE).
//
//   VideoOptions options;
//   options.audio_path = "a.wav";
//   auto video = VideoWriter::open("out.mp4", 640, 640, options);
//   if (!video) return video.error();
//   for (...) MT_RETURN_IF_ERROR((*video)->write_frame(image));
//   MT_RETURN_IF_ERROR((*video)->finish());
//
// Not thread-safe; one thread drives a writer.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <memory>
#include <string>

#include "mt/core/error.h"
#include "mt/core/posix.h"
#include "mt/render/image.h"

namespace mt::render {

struct VideoOptions {
  int fps = 30;                // frames per second, 1..240
  std::string audio_path;      // optional WAV (any format ffmpeg reads); empty: no audio
  std::string codec = "auto";  // "auto": libx264 if ffmpeg has it, else mpeg4; or an encoder name
  int crf = 18;                // libx264 quality (0 best .. 51); mpeg4 uses -q:v 2
  std::string ffmpeg = "ffmpeg";  // program name (searched in PATH) or path
};

class VideoWriter {
 public:
  // Starts ffmpeg for a width × height video at `path` (the container follows the file name's
  // extension, e.g. .mp4, .mkv, .mov). Errors: kInvalidArgument (odd or non-positive size:
  // yuv420p needs even sizes; fps out of range; a path without a file name), kNotFound
  // (ffmpeg not found, naming the program; the audio file missing), kNotSupported (the
  // requested encoder is not in this ffmpeg), kPermissionDenied / kIo (the output folder),
  // each naming the file.
  static Expected<std::unique_ptr<VideoWriter>> open(const std::string& path, int width, int height,
                                                     VideoOptions options = {});

  // Sends one frame (its size must be the video's). kInvalidArgument for a wrong size;
  // kIo when ffmpeg has gone (with the tail of its stderr); after an error the writer is
  // failed and only its destructor is left to call.
  Status write_frame(const Image& frame);

  // Ends the input, waits for ffmpeg, checks its exit status and renames the temporary
  // file to the output path. Errors carry the tail of ffmpeg's stderr; the temporary file is
  // removed then. kInvalidArgument when no frame was written. Call once.
  Status finish();

  // Abandons an unfinished video: kills ffmpeg and removes the temporary file.
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  const std::string& path() const { return path_; }
  const std::string& encoder() const { return encoder_; }  // e.g. "libx264"
  uint64_t frames_written() const { return frames_; }

 private:
  VideoWriter() = default;
  Error ffmpeg_failed(const std::string& what);  // waits, cleans up, adds stderr tail
  void abandon();

  std::string path_, temp_path_, encoder_, ffmpeg_;
  int width_ = 0, height_ = 0;
  pid_t pid_ = -1;
  UniqueFd input_;   // our end of ffmpeg's stdin
  UniqueFd stderr_;  // memfd that collects ffmpeg's stderr
  uint64_t frames_ = 0;
  bool done_ = false;
};

// Which video encoder `codec` ("auto" or a name) resolves to in the ffmpeg at `ffmpeg`
// (runs `ffmpeg -hide_banner -encoders`). Errors as for VideoWriter::open.
Expected<std::string> resolve_video_encoder(const std::string& ffmpeg, const std::string& codec);

}  // namespace mt::render
