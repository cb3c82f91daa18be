# synth/: filled by later issues (see docs/architecture.md). An INTERFACE library for now so that the
# layer arrows of STYLE.md already hold in the link graph.
add_library(lucent_synth INTERFACE)
target_link_libraries(lucent_synth INTERFACE lucent_model lucent_storage)
