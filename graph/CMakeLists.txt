# graph/: topology only (docs/architecture.md): the oneTBB flow graphs of `lucent fit` over the stage bodies
# of nodes/, with the run file as the single source of truth.
lucent_add_library(lucent_graph
  SRCS fit_run.cc
  DEPS lucent_nodes TBB::tbb)

lucent_add_benchmark(fit_pipeline_benchmark SRCS fit_pipeline_benchmark.cc
  DEPS lucent_graph lucent_synth lucent_nodes_fixtures)
lucent_add_test(mesh_fit SRCS mesh_fit_test.cc DEPS lucent_graph lucent_nodes_fixtures)
