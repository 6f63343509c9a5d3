target_sources(safetune_engine PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/artifact_json.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/checkpoint_io.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/dqn_trainer.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/meta_trainer.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/replay_buffer.cc)
