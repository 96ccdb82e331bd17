#include "importers/video_decoder.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/channel_layout.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswresample/swresample.h>
#include <libswscale/swscale.h>
}

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "core/base/error.h"

namespace speechmesh {
namespace {

std::string AvError(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

struct FormatCloser {
  void operator()(AVFormatContext* c) const { avformat_close_input(&c); }
};
struct CodecCloser {
  void operator()(AVCodecContext* c) const { avcodec_free_context(&c); }
};
struct FrameFree {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};
struct PacketFree {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct SwsFree {
  void operator()(SwsContext* s) const { sws_freeContext(s); }
};
struct SwrFree {
  void operator()(SwrContext* s) const { swr_free(&s); }
};

std::unique_ptr<AVCodecContext, CodecCloser> OpenDecoder(const AVStream* st, const std::string& path,
                                                         const char* what) {
  const AVCodec* codec = avcodec_find_decoder(st->codecpar->codec_id);
  if (codec == nullptr) {
    throw Error("video '" + path + "': its " + what + " codec '" + avcodec_get_name(st->codecpar->codec_id) +
                "' has no decoder in this FFmpeg");
  }
  std::unique_ptr<AVCodecContext, CodecCloser> ctx(avcodec_alloc_context3(codec));
  if (!ctx) throw Error("video '" + path + "': out of memory");
  int rc = avcodec_parameters_to_context(ctx.get(), st->codecpar);
  if (rc >= 0) {
    ctx->thread_count = 1;
    ctx->pkt_timebase = st->time_base;
    rc = avcodec_open2(ctx.get(), codec, nullptr);
  }
  if (rc < 0)
    throw Error("video '" + path + "': cannot open its " + what + " decoder '" + codec->name +
                "': " + AvError(rc));
  return ctx;
}

}  // namespace

DecodedVideo DecodeVideo(const std::string& path, const std::function<void(const GreyFrame&)>& on_frame,
                         double min_seconds) {
  av_log_set_level(AV_LOG_ERROR);
  AVFormatContext* raw = nullptr;
  int rc = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (rc < 0) throw Error("video '" + path + "': cannot open: " + AvError(rc));
  std::unique_ptr<AVFormatContext, FormatCloser> fmt(raw);
  rc = avformat_find_stream_info(fmt.get(), nullptr);
  if (rc < 0) throw Error("video '" + path + "': cannot read its streams: " + AvError(rc));
  const int vi = av_find_best_stream(fmt.get(), AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (vi < 0) throw Error("video '" + path + "': holds no video stream");
  const int ai = av_find_best_stream(fmt.get(), AVMEDIA_TYPE_AUDIO, -1, vi, nullptr, 0);
  if (ai < 0)
    throw Error("video '" + path + "': holds no audio stream (the face is learned from its speech)");
  AVStream* vs = fmt->streams[vi];
  AVStream* as = fmt->streams[ai];
  auto vdec = OpenDecoder(vs, path, "video");
  auto adec = OpenDecoder(as, path, "audio");

  DecodedVideo out;
  out.video_codec = vdec->codec->name;
  out.audio_codec = adec->codec->name;
  out.width = vdec->width;
  out.height = vdec->height;
  const AVRational fr = vs->avg_frame_rate.num > 0 ? vs->avg_frame_rate : vs->r_frame_rate;
  out.nominal_fps = fr.num > 0 && fr.den > 0 ? av_q2d(fr) : 0.0;
  out.audio_rate = adec->sample_rate;
  out.audio_channels = adec->ch_layout.nb_channels;
  if (out.audio_rate <= 0 || out.audio_channels <= 0)
    throw Error("video '" + path + "': its audio stream has no sample rate or channels");

  AVChannelLayout mono = AV_CHANNEL_LAYOUT_MONO;
  SwrContext* swr_raw = nullptr;
  rc = swr_alloc_set_opts2(&swr_raw, &mono, AV_SAMPLE_FMT_FLT, adec->sample_rate, &adec->ch_layout,
                           adec->sample_fmt, adec->sample_rate, 0, nullptr);
  std::unique_ptr<SwrContext, SwrFree> swr(swr_raw);
  if (rc < 0 || (rc = swr_init(swr.get())) < 0)
    throw Error("video '" + path + "': cannot mix its audio down: " + AvError(rc));

  std::unique_ptr<AVFrame, FrameFree> frame(av_frame_alloc());
  std::unique_ptr<AVPacket, PacketFree> pkt(av_packet_alloc());
  std::unique_ptr<SwsContext, SwsFree> sws;
  std::vector<std::uint8_t> grey;
  std::vector<double> video_pts;  // seconds, the stream's clock
  double audio_start = std::numeric_limits<double>::quiet_NaN();
  std::vector<float> chunk;
  int sws_w = 0, sws_h = 0, sws_fmt = -1;

  // The frames are handed on once the audio's first timestamp is known (it sets the clock), which the
  // container interleaves within a fraction of a second; until then they wait as copies.
  struct Pending {
    std::vector<std::uint8_t> pixels;
    int width, height;
    double pts;
  };
  std::vector<Pending> pending;
  auto emit = [&](std::span<const std::uint8_t> px, int w, int h, double pts) {
    GreyFrame g;
    g.width = w;
    g.height = h;
    g.pixels = px;
    g.time_s = pts - audio_start;
    g.index = out.frames++;
    out.frame_times.push_back(g.time_s);
    on_frame(g);
  };
  auto flush_pending = [&] {
    for (auto& p : pending) emit(p.pixels, p.width, p.height, p.pts);
    pending.clear();
  };

  auto take_video = [&] {
    while ((rc = avcodec_receive_frame(vdec.get(), frame.get())) >= 0) {
      const std::int64_t ts =
          frame->best_effort_timestamp != AV_NOPTS_VALUE ? frame->best_effort_timestamp : frame->pts;
      double pts = ts == AV_NOPTS_VALUE ? (video_pts.empty() ? 0.0 : video_pts.back() + 1.0 / out.nominal_fps)
                                        : static_cast<double>(ts) * av_q2d(vs->time_base);
      if (!video_pts.empty() && pts <= video_pts.back()) pts = video_pts.back() + 1e-6;
      video_pts.push_back(pts);
      const int w = frame->width, h = frame->height;
      if (!sws || w != sws_w || h != sws_h || frame->format != sws_fmt) {
        sws.reset(sws_getContext(w, h, static_cast<AVPixelFormat>(frame->format), w, h, AV_PIX_FMT_GRAY8,
                                 SWS_BILINEAR, nullptr, nullptr, nullptr));
        if (!sws) throw Error("video '" + path + "': cannot convert its pixel format to grey");
        sws_w = w;
        sws_h = h;
        sws_fmt = frame->format;
      }
      grey.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
      std::uint8_t* dst[4] = {grey.data(), nullptr, nullptr, nullptr};
      int dst_stride[4] = {w, 0, 0, 0};
      sws_scale(sws.get(), frame->data, frame->linesize, 0, h, dst, dst_stride);
      av_frame_unref(frame.get());
      if (std::isnan(audio_start)) {
        pending.push_back({grey, w, h, pts});
      } else {
        emit(grey, w, h, pts);
      }
    }
    if (rc != AVERROR(EAGAIN) && rc != AVERROR_EOF)
      throw Error("video '" + path + "': video decoding failed: " + AvError(rc));
  };
  auto take_audio = [&] {
    while ((rc = avcodec_receive_frame(adec.get(), frame.get())) >= 0) {
      if (std::isnan(audio_start)) {
        const std::int64_t ts =
            frame->best_effort_timestamp != AV_NOPTS_VALUE ? frame->best_effort_timestamp : frame->pts;
        audio_start = ts == AV_NOPTS_VALUE ? 0.0 : static_cast<double>(ts) * av_q2d(as->time_base);
        flush_pending();
      }
      const int max_out = swr_get_out_samples(swr.get(), frame->nb_samples);
      chunk.resize(static_cast<std::size_t>(std::max(max_out, 0)));
      auto* dst = reinterpret_cast<std::uint8_t*>(chunk.data());
      const int n = swr_convert(swr.get(), &dst, max_out,
                                const_cast<const std::uint8_t**>(frame->extended_data), frame->nb_samples);
      if (n < 0) throw Error("video '" + path + "': audio conversion failed: " + AvError(n));
      out.audio.insert(out.audio.end(), chunk.begin(), chunk.begin() + n);
      av_frame_unref(frame.get());
    }
    if (rc != AVERROR(EAGAIN) && rc != AVERROR_EOF)
      throw Error("video '" + path + "': audio decoding failed: " + AvError(rc));
  };

  while ((rc = av_read_frame(fmt.get(), pkt.get())) >= 0) {
    if (pkt->stream_index == vi) {
      rc = avcodec_send_packet(vdec.get(), pkt.get());
      av_packet_unref(pkt.get());
      if (rc < 0 && rc != AVERROR_INVALIDDATA)
        throw Error("video '" + path + "': video decoding failed: " + AvError(rc));
      take_video();
    } else if (pkt->stream_index == ai) {
      rc = avcodec_send_packet(adec.get(), pkt.get());
      av_packet_unref(pkt.get());
      if (rc < 0 && rc != AVERROR_INVALIDDATA)
        throw Error("video '" + path + "': audio decoding failed: " + AvError(rc));
      take_audio();
    } else {
      av_packet_unref(pkt.get());
    }
  }
  if (rc != AVERROR_EOF) throw Error("video '" + path + "': reading failed: " + AvError(rc));
  avcodec_send_packet(adec.get(), nullptr);
  take_audio();
  if (std::isnan(audio_start)) throw Error("video '" + path + "': its audio stream holds no samples");
  avcodec_send_packet(vdec.get(), nullptr);
  take_video();
  flush_pending();
  // What the resampler still holds.
  chunk.resize(4096);
  for (;;) {
    auto* dst = reinterpret_cast<std::uint8_t*>(chunk.data());
    const int n = swr_convert(swr.get(), &dst, static_cast<int>(chunk.size()), nullptr, 0);
    if (n <= 0) break;
    out.audio.insert(out.audio.end(), chunk.begin(), chunk.begin() + n);
  }
  if (out.frames == 0) throw Error("video '" + path + "': holds no decodable video frames");
  const double period = out.nominal_fps > 0.0 ? 1.0 / out.nominal_fps : 0.04;
  out.duration_s = out.frame_times.back() - out.frame_times.front() + period;
  const double audio_s = static_cast<double>(out.audio.size()) / out.audio_rate;
  if (std::min(out.duration_s, audio_s) < min_seconds) {
    throw Error("video '" + path + "': lasts " + std::to_string(std::min(out.duration_s, audio_s)) +
                " s, shorter than " + std::to_string(min_seconds) + " s");
  }
  return out;
}

}  // namespace speechmesh
