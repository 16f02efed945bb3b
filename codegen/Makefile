# Build the C programs against the committed generated/ folder: no Python step.
#
#   make -C codegen run        build and run the closed-loop example (prints one JSON line)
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
KERNELS := $(GENERATED)/$(ARM).c
HEADERS := $(GENERATED)/$(ARM).h $(GENERATED)/example_params.h

.PHONY: run example warnings clean

run: $(EXAMPLE)
	$(abspath $(EXAMPLE))

example: $(EXAMPLE)

$(EXAMPLE): closed_loop_example.c $(KERNELS) $(HEADERS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -I$(GENERATED) closed_loop_example.c $(KERNELS) -o $@ -lm

warnings:
	for f in $(GENERATED)/*.c; do $(CC) -Wall -Wextra -Werror -c $$f -o /dev/null || exit 1; done

clean:
	rm -rf $(BUILD)
