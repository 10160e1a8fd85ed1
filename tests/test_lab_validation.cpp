// The laboratory refuses impossible protocols with the field, the rule and the value.
#include "core/lab.h"

#include <catch2/catch.hpp>

using namespace stalk;

TEST_CASE("overlapping tools and bad protocol values are refused", "[lab][validation]") {
    BendingProtocol b;
    b.span = 0.008;  // two supports of radius 5 mm 8 mm apart overlap
    CHECK_THROWS_WITH(validate(b, 0.0182), Catch::Contains("tests.bending.span") && Catch::Contains("overlap") &&
                                               Catch::Contains("0.008"));
    b = BendingProtocol{};
    b.speed = -1;
    CHECK_THROWS_WITH(validate(b, 0.0182), Catch::Contains("tests.bending.speed") && Catch::Contains("> 0"));
    b = BendingProtocol{};
    b.time_step_fraction = 1.5;
    CHECK_THROWS_WITH(validate(b, 0.0182), Catch::Contains("tests.bending.time_step_fraction") &&
                                               Catch::Contains("(0, 1]") && Catch::Contains("1.5"));
    CuttingProtocol c;
    c.support_span = 0.010;  // 2 x 5 mm supports + 1 mm knife do not fit in 10 mm
    CHECK_THROWS_WITH(validate(c, 0.0182), Catch::Contains("tests.cutting.support_span") && Catch::Contains("overlap"));
    c = CuttingProtocol{};
    c.knife_half_length = 0.005;  // shorter than the specimen radius: the knife cannot cut through
    CHECK_THROWS_WITH(validate(c, 0.0182), Catch::Contains("tests.cutting.knife_half_length"));
    CompressionProtocol k;
    k.end_deflection = 0.99;
    CHECK_THROWS_WITH(validate(k), Catch::Contains("tests.compression.end_deflection") && Catch::Contains("(0, 0.95)"));
    // a bending span longer than the specimen is refused when the specimen exists
    BendingProtocol longspan;
    longspan.span = 0.2;
    CHECK_THROWS_WITH(run_bending(SpecimenSpec{}, MaterialSpec{}, longspan, 1), Catch::Contains("tests.bending.span") &&
                                                                                 Catch::Contains("specimen length"));
    // and the same values pass
    CHECK_NOTHROW(validate(BendingProtocol{}, 0.0182));
    CHECK_NOTHROW(validate(CuttingProtocol{}, 0.0182));
}
