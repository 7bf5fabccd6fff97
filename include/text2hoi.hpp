// text2hoi.hpp — the one header to include.
//
// text2hoi turns a text prompt and an object mesh into a 3D hand-object interaction
// (both hands and the object moving over time) with the method of Text2HOI (CVPR 2024).
// Every network runs in these headers on weights stored in one flat file (GGUF, see
// weights_tools/FORMAT.md). Header-only, C++17; the only dependencies are Eigen and the
// standard library's threads.
//
// Quick start:
//
//   #include <text2hoi.hpp>
//   t2h::Result<t2h::Model> model = t2h::Model::open("model.t2h.gguf");
//   if (!model) { std::puts(model.status().message().c_str()); return 1; }
//   t2h::GenerateOptions options;
//   options.text = "Pick up the mug with your right hand.";
//   t2h::Result<t2h::Generation> g = model->generate(options);   // see pipeline.hpp
//
// The headers, in the order data flows through them:
//   numeric core
//     text2hoi/status.hpp       Status and Result<T>: how every fallible call reports failure
//     text2hoi/tensor.hpp       Shape, TensorView, Tensor (float32, row-major, PyTorch order)
//     text2hoi/ops.hpp          GEMM, Linear, LayerNorm, BatchNorm, softmax, activations
//     text2hoi/bf16.hpp         bfloat16 products on AVX512-BF16 (opt-in, detected at run time)
//     text2hoi/attention.hpp    multi-head self-attention with causal and key-padding masks
//     text2hoi/rng.hpp          the seeded, counter-based generator behind every random draw
//     text2hoi/parallel.hpp     the thread pool the stages share (same bits on any count)
//     text2hoi/rotation.hpp     rot6d, axis-angle and 3×3 rotation helpers
//   the flat file
//     text2hoi/weights.hpp      the weight file: reader (mmap / caller bytes), writer, StageLoader
//     text2hoi/layers.hpp       Linear, LayerNorm, BatchNorm as views of a weight file
//     text2hoi/transformer.hpp  encoder stacks: PyTorch post-LN and CLIP pre-LN
//   text
//     text2hoi/tokenizer.hpp    CLIP's byte-level BPE tokenizer: text → token ids
//     text2hoi/clip.hpp         CLIP's text tower: token ids → c_text
//     text2hoi/lookup.hpp       hand type and object name from c_text by CLIP similarity
//   object, contact, length
//     text2hoi/mesh_io.hpp      OBJ, PLY and GLB readers
//     text2hoi/placement.hpp    a user's mesh into the model's frame (not the release's): up
//                               axis, units, on the table
//     text2hoi/geometry.hpp     farthest point sampling, normalisation, object posing
//     text2hoi/pointnet.hpp     PointNet features of the object points
//     text2hoi/cvae.hpp         the motion-length and contact-map CVAE decoders
//   motion diffusion
//     text2hoi/denoiser.hpp     the motion diffusion transformer: x̂0 = f(x_t, t, text, object)
//     text2hoi/sampler.hpp      the cosine DDPM schedule and the sampling loop x_T → x_0
//   hands
//     text2hoi/hand.hpp         the MANO hand layer: pose → vertices and 21 joints per frame
//     text2hoi/refiner.hpp      the hand refiner: x̃ = x̂ + Δ from joints, object and contact
//     text2hoi/hold.hpp         holding (not the release's): the object moved only in a
//                               gripping hand, at rest on the table otherwise
//     text2hoi/verb.hpp         the prompt's verb and its motion in the held object's path
//     text2hoi/settle.hpp       settling (not the release's): hands onto the held object,
//                               out of it, fingers curled onto its surface
//   all of it, and out
//     text2hoi/pipeline.hpp     Model / Pipeline: text + object → a Generation, in one call
//     text2hoi/gltf.hpp         animated GLB export
//     text2hoi/export.hpp       a Generation as files: GLB (hands, object, contact colours) and JSON
//   from C and other languages (not included here: see its top for how to build it)
//     text2hoi/c_api.h          opaque handles, status codes with messages, caller-sized buffers
//
// Build switches (define before including): T2H_ASSERT(cond) replaces assert() for
// internal preconditions; T2H_NO_MMAP reads files into memory instead of mapping them;
// T2H_NO_THREADS starts no thread (every parallel part runs on the calling thread).
#pragma once

#include "text2hoi/status.hpp"
#include "text2hoi/tensor.hpp"
#include "text2hoi/ops.hpp"
#include "text2hoi/bf16.hpp"
#include "text2hoi/attention.hpp"
#include "text2hoi/rng.hpp"
#include "text2hoi/parallel.hpp"
#include "text2hoi/rotation.hpp"
#include "text2hoi/weights.hpp"
#include "text2hoi/layers.hpp"
#include "text2hoi/transformer.hpp"
#include "text2hoi/tokenizer.hpp"
#include "text2hoi/clip.hpp"
#include "text2hoi/lookup.hpp"
#include "text2hoi/mesh_io.hpp"
#include "text2hoi/placement.hpp"
#include "text2hoi/geometry.hpp"
#include "text2hoi/pointnet.hpp"
#include "text2hoi/cvae.hpp"
#include "text2hoi/denoiser.hpp"
#include "text2hoi/imputation.hpp"
#include "text2hoi/sampler.hpp"
#include "text2hoi/hand.hpp"
#include "text2hoi/refiner.hpp"
#include "text2hoi/settle.hpp"
#include "text2hoi/hold.hpp"
#include "text2hoi/verb.hpp"
#include "text2hoi/constraints.hpp"
#include "text2hoi/pipeline.hpp"
#include "text2hoi/sequence.hpp"
#include "text2hoi/gltf.hpp"
#include "text2hoi/export.hpp"
