# Static checks of deploy/ against this build (tests/deploy/deploy_check.py; no container engine).
#   deploy_static   the deploy files as committed
#   deploy_mutants  broken copies of them, each of which the check must report
set(deploy_check ${CMAKE_CURRENT_SOURCE_DIR}/deploy_check.py)
add_test(NAME deploy_static
         COMMAND /usr/bin/python3 ${deploy_check} --source ${PROJECT_SOURCE_DIR} --build ${PROJECT_BINARY_DIR})
add_test(NAME deploy_mutants
         COMMAND /usr/bin/python3 ${deploy_check} --source ${PROJECT_SOURCE_DIR} --build ${PROJECT_BINARY_DIR}
                 --mutants)
set_tests_properties(deploy_static deploy_mutants PROPERTIES TIMEOUT 300 LABELS deploy)
