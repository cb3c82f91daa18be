# nodes/: one pipeline stage per file, each a plain function with Options, input and output
# (docs/architecture.md). OpenCV stays inside the .cc files.
lucent_add_library(lucent_nodes
  SRCS
    fit_config.cc
    fit_variants.cc
    mesh_render.cc
    mesh_samples.cc
    noise_floor.cc
    predict.cc
    render.cc
    report_figures.cc
    sample_binning.cc
    selection.cc
    spot_detector.cc
  DEPS lucent_storage)
target_link_libraries(lucent_nodes PRIVATE OpenCV::imgproc TBB::tbb)

# Synthetic spot frames with known truth for the tests of nodes/ and graph/; never in the product.
lucent_add_library(lucent_nodes_fixtures
  SRCS spot_accuracy.cc test_frames.cc test_mesh_sweep.cc
  DEPS lucent_nodes lucent_model)

lucent_add_test(spot_detector SRCS spot_detector_test.cc DEPS lucent_nodes_fixtures)
lucent_add_test(selection SRCS selection_test.cc DEPS lucent_nodes)
lucent_add_test(sample_binning SRCS sample_binning_test.cc DEPS lucent_nodes_fixtures)
lucent_add_test(noise_floor SRCS noise_floor_test.cc DEPS lucent_nodes_fixtures)
lucent_add_test(test_frames SRCS test_frames_test.cc DEPS lucent_nodes_fixtures)
lucent_add_test(fit_variants SRCS fit_variants_test.cc DEPS lucent_nodes lucent_model_fixtures)
lucent_add_test(fit_config SRCS fit_config_test.cc DEPS lucent_nodes)
lucent_add_test(mesh_render SRCS mesh_render_test.cc DEPS lucent_nodes)
lucent_add_test(render SRCS render_test.cc DEPS lucent_nodes)
lucent_add_test(report_figures SRCS report_figures_test.cc DEPS lucent_nodes)
lucent_add_benchmark(render_benchmark SRCS render_benchmark.cc DEPS lucent_nodes)
lucent_add_benchmark(mesh_render_benchmark SRCS mesh_render_benchmark.cc DEPS lucent_nodes)
lucent_add_test(mesh_samples SRCS mesh_samples_test.cc DEPS lucent_nodes_fixtures)
