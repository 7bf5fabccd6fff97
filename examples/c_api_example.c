/* c_api_example — text2hoi from plain C (C99) through text2hoi/c_api.h; c_api_impl.cpp is
 * the one C++ file the program links.
 *   example_c_api MODEL.t2h.gguf OUT.glb [FRAMES] */
#include <text2hoi/c_api.h>

#include <stdio.h>
#include <stdlib.h>

/* After every diffusion step; returning nonzero would cancel the generation. */
static int progress(void* user, int64_t done, int64_t total) {
  int* quarters = (int*)user;
  if (done * 4 >= (*quarters + 1) * total) fprintf(stderr, "diffusion %d%%\n", 25 * ++*quarters);
  return 0;
}

int main(int argc, char** argv) {
  static const char* hand_names[] = {"auto", "right", "left", "both"};
  t2h_error err;
  t2h_model* model = NULL;
  t2h_generation* g = NULL;
  uint8_t* glb = NULL;
  int quarters = 0, exit_code = 1;
  if (argc < 3) {
    fputs("usage: example_c_api MODEL.t2h.gguf OUT.glb [FRAMES]\n", stderr);
    return 2;
  }
  if (t2h_model_open(argv[1], &model, &err) != T2H_OK) goto fail;

  t2h_generate_options options = {0}; /* all zero: every default */
  options.text = "Pass the mug from the left hand to the right hand.";
  options.seed = 7;
  options.frames = argc > 3 ? atoi(argv[3]) : 0;
  options.progress = progress;
  options.progress_user = &quarters;
  if (t2h_generate(model, &options, &g, &err) != T2H_OK) goto fail;

  t2h_generation_info info;
  if (t2h_generation_get_info(g, &info, &err) != T2H_OK) goto fail;
  printf("hand type: %s, object: %s, %lld frames, %.0f ms\n", hand_names[info.hand_type], info.object_name, (long long)info.frames,
         info.timings.total);

  /* No copy: a pointer into the generation, [frames, 21, 3] metres; joint 0 is the wrist. */
  t2h_shape shape;
  const float* joints = NULL;
  t2h_array which = info.hand_type == T2H_HAND_LEFT ? T2H_ARRAY_LEFT_JOINTS : T2H_ARRAY_RIGHT_JOINTS;
  if (t2h_generation_array(g, which, &shape, &joints, &err) != T2H_OK) goto fail;
  printf("wrist in frame 0: (%.3f, %.3f, %.3f) m of [%lld, %lld, %lld] joints\n", joints[0], joints[1], joints[2],
         (long long)shape.dims[0], (long long)shape.dims[1], (long long)shape.dims[2]);

  /* A copy into a buffer of ours: ask the size, then copy. */
  size_t size = 0;
  if (t2h_generation_glb(g, NULL, 0, &size, &err) != T2H_OK) goto fail;
  glb = malloc(size);
  if (!glb) {
    fputs("out of memory\n", stderr);
    goto done;
  }
  if (t2h_generation_glb(g, glb, size, &size, &err) != T2H_OK) goto fail;
  FILE* out = fopen(argv[2], "wb");
  int written = out && fwrite(glb, 1, size, out) == size;
  if (out) written = fclose(out) == 0 && written;
  if (!written) {
    fprintf(stderr, "cannot write '%s'\n", argv[2]);
    goto done;
  }
  printf("wrote %s (%zu bytes)\n", argv[2], size);
  exit_code = 0;
  goto done;

fail:
  fprintf(stderr, "%s: %s\n", t2h_status_code_name(err.code), err.message);
done:
  free(glb);
  t2h_generation_free(g);
  t2h_model_free(model);
  return exit_code;
}
