# Build the C programs against the committed generated/ folder: no Python step.
#
#   make -C codegen run        build and run the closed-loop example (prints one JSON line)
#   make -C codegen robot      build and run the robot-loop example around the C controller (one JSON line)
#   make -C codegen warnings   compile generated/*.c with -Wall -Wextra -Werror (what CI checks)
#   make -C codegen clean
#
# CC, CFLAGS and BUILD (the output folder, default codegen/build) can be set on the command line.

CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra
BUILD ?= build
GENERATED := ../generated
ARM := mmbc_puma560

EXAMPLE := $(BUILD)/closed_loop_example
ROBOT := $(BUILD)/robot_loop_example
KERNELS := $(GENERATED)/$(ARM).c
HEADERS := $(GENERATED)/$(ARM).h $(GENERATED)/example_params.h example_motion.h

.PHONY: run example robot warnings clean

run: $(EXAMPLE)
	$(abspath $(EXAMPLE))

example: $(EXAMPLE)

$(EXAMPLE): closed_loop_example.c $(KERNELS) $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -I$(GENERATED) -I. closed_loop_example.c $(KERNELS) -o $@ -lm

robot: $(ROBOT)
	$(abspath $(ROBOT))

$(ROBOT): robot_loop_example.c mmbc_controller.c mmbc_controller.h $(KERNELS) $(HEADERS) $(GENERATED)/mmbc_config.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -I$(GENERATED) -I. robot_loop_example.c mmbc_controller.c $(KERNELS) -o $@ -lm

warnings:
	for f in $(GENERATED)/*.c; do $(CC) -Wall -Wextra -Werror -c $$f -o /dev/null || exit 1; done
	$(CC) -Wall -Wextra -Werror -I$(GENERATED) -I. -c mmbc_controller.c -o /dev/null

clean:
	rm -rf $(BUILD)
