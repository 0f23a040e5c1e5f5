// Tables in one HDF5 file (ct/io/hdf5_tables): read back with h5py (Debian's python3-h5py, the independent reader),
// every column with its type and values — integers, numbers with empty/nan/inf cells, strings; ragged rows padded;
// the same tables give the same bytes; bad names and rows are refused naming them, nothing written.
#include "ct/io/hdf5_tables.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <utility>

#include "ct/error.hpp"
#include "testutil.hpp"

using namespace ct;

TEST(Hdf5Tables, ReadBackByH5pyColumnByColumn) {
  test::TempDir tmp;
  const std::vector<io::NamedTable> tables = {
      {"particles", "id,x,flags,theta_sum\n0,1.5,bent|split,\n1,-2.25e3,,nan\n2,7,failed,inf\n", {"flags"}},
      {"contacts", "id_a,id_b,gap\n0,1,0.5\n0,wall,-0.1\n1\n", {"id_b"}},  // a short row padded
  };
  const std::vector<std::pair<std::string, std::string>> attrs = {{"report_json", "{\"a\": 1}"}};
  const auto f = tmp / "results.h5";
  io::write_tables_hdf5(f, tables, attrs);
  std::string out;
  const int rc = test::run_python(R"PY(
import sys, math, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
assert sorted(f.keys()) == ["contacts", "particles"], list(f.keys())
assert f.attrs["report_json"] == '{"a": 1}' or f.attrs["report_json"] == b'{"a": 1}'
p = f["particles"]
assert p.attrs["columns"] in ("id,x,flags,theta_sum", b"id,x,flags,theta_sum")
assert p["id"].dtype == np.float64 and list(p["id"][...]) == [0, 1, 2]
assert p["x"].dtype == np.float64 and list(p["x"][...]) == [1.5, -2250.0, 7.0]
t = p["theta_sum"][...]
assert p["theta_sum"].dtype == np.float64 and math.isnan(t[0]) and math.isnan(t[1]) and t[2] == math.inf
fl = [x.decode() if isinstance(x, bytes) else x for x in p["flags"][...]]
assert fl == ["bent|split", "", "failed"], fl
c = f["contacts"]
assert c["id_a"].dtype == np.float64 and list(c["id_a"][...]) == [0, 0, 1]
assert h5py.check_string_dtype(c["id_b"].dtype) is not None and h5py.check_string_dtype(p["flags"].dtype) is not None
ib = [x.decode() if isinstance(x, bytes) else x for x in c["id_b"][...]]
assert ib == ["1", "wall", ""], ib
g = c["gap"][...]
assert c["gap"].dtype == np.float64 and g[0] == 0.5 and g[1] == -0.1 and math.isnan(g[2])
print("ok")
)PY",
                                 {f.string()}, &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("ok"), std::string::npos) << out;
  // the types are the table's, not the cells': an all-empty text column stays text, an all-integer one float64
  const std::vector<io::NamedTable> other = {{"particles", "id,x,flags,theta_sum\n5,2,,1\n", {"flags"}}};
  io::write_tables_hdf5(tmp / "other.h5", other);
  EXPECT_EQ(test::run_python("import sys, h5py, numpy as np\nf = h5py.File(sys.argv[1], 'r')['particles']\n"
                             "assert h5py.check_string_dtype(f['flags'].dtype) is not None\n"
                             "assert f['id'].dtype == np.float64 and f['theta_sum'].dtype == np.float64\n",
                             {(tmp / "other.h5").string()}, &out),
            0)
      << out;
  // the same tables, the same bytes (no time stamps)
  io::write_tables_hdf5(tmp / "again.h5", tables, attrs);
  EXPECT_EQ(test::slurp(f), test::slurp(tmp / "again.h5"));
}

TEST(Hdf5Tables, BadInputNamesItAndWritesNothing) {
  test::TempDir tmp;
  const auto f = tmp / "r.h5";
  const std::vector<io::NamedTable> bad_name = {{"par ticles", "a\n1\n"}};
  EXPECT_THROW(io::write_tables_hdf5(f, bad_name), ParameterError);
  const std::vector<io::NamedTable> long_row = {{"t", "a,b\n1,2\n1,2,3\n"}};
  try {
    io::write_tables_hdf5(f, long_row);
    FAIL() << "a row with more cells than columns was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'t' line 3"), std::string::npos) << e.what();
  }
  const std::vector<io::NamedTable> no_header = {{"t", ""}};
  EXPECT_THROW(io::write_tables_hdf5(f, no_header), InputError);
  const std::vector<io::NamedTable> text_in_numbers = {{"t", "a,b\n1,x\n"}};
  try {
    io::write_tables_hdf5(f, text_in_numbers);
    FAIL() << "text in a number column was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("column 'b' row 1: 'x'"), std::string::npos) << e.what();
  }
  const std::vector<io::NamedTable> twice = {{"t", "a\n1\n"}, {"t", "b\n2\n"}};
  EXPECT_THROW(io::write_tables_hdf5(f, twice), ParameterError);
  const std::vector<io::NamedTable> column_twice = {{"t", "a,a\n1,2\n"}};
  EXPECT_THROW(io::write_tables_hdf5(f, column_twice), InputError);
  EXPECT_FALSE(std::filesystem::exists(f));
  const std::vector<io::NamedTable> ok = {{"t", "a\n1\n"}};
  EXPECT_THROW(io::write_tables_hdf5(tmp / "no" / "such" / "dir.h5", ok), ResourceError);
  for (const auto& e : std::filesystem::directory_iterator(tmp.path)) ADD_FAILURE() << "left behind: " << e.path();
}
