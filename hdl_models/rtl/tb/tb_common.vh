// Shared by the replay benches, `include'd inside the bench module by its tb_ports.vh
// (vectors.rtl_replay.write_tb_params; iverilog -I on this folder): the +dir= set folder, the
// word compare and the RESULT line rtl_replay parses, so every bench reports mismatches and
// totals the same way.
    reg [1023:0] dir;           // +dir=PATH: the vector set's folder
    integer errors = 0, words = 0;

    // reads +dir=; without it the bench reports why and stops before reading any file
    task tb_open;
        begin
            if (!$value$plusargs("dir=%s", dir)) begin
                $display("RESULT error=no +dir given");
                $finish;
            end
        end
    endtask

    // one compared word; the first 20 differences are printed, all are counted
    task check;
        input [8*12-1:0] port;
        input integer cs, index;
        input [63:0] expected, got;
        begin
            words = words + 1;
            if (expected !== got) begin
                if (errors < 20)
                    $display("MISMATCH port %0s case %0d index %0d expected %h got %h", port, cs, index,
                             expected, got);
                errors = errors + 1;
            end
        end
    endtask

    task tb_result;
        begin
            $display("RESULT errors=%0d words=%0d", errors, words);
            $finish;
        end
    endtask
