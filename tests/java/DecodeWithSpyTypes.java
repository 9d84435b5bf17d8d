// Decodes LCM messages the way lcm-spy does: the class is found on the class path by the
// message's fingerprint (lcm.spy.LCMTypeDatabase), then built from the bytes. Prints
// "class field=value ..." per file; arrays of numbers as comma-separated values.
import java.io.PrintStream;
import java.lang.reflect.Array;
import java.lang.reflect.Field;
import java.lang.reflect.Modifier;
import java.nio.ByteBuffer;
import java.nio.file.Files;
import java.nio.file.Paths;

public class DecodeWithSpyTypes {
    public static void main(String[] args) throws Exception {
        PrintStream stdout = new PrintStream(System.out, true, "UTF-8");
        lcm.spy.LCMTypeDatabase db = new lcm.spy.LCMTypeDatabase();
        for (String path : args) {
            byte[] data = Files.readAllBytes(Paths.get(path));
            long fingerprint = ByteBuffer.wrap(data, 0, 8).getLong();
            Class<?> cls = db.getClassByFingerprint(fingerprint);
            if (cls == null) {
                stdout.println("UNKNOWN " + Long.toHexString(fingerprint));
                continue;
            }
            Object msg = cls.getConstructor(byte[].class).newInstance((Object) data);
            StringBuilder out = new StringBuilder(cls.getName());
            for (Field f : cls.getFields()) {
                if (Modifier.isStatic(f.getModifiers())) continue;
                out.append('\t').append(f.getName()).append('=').append(show(f.get(msg)));
            }
            stdout.println(out);
        }
    }

    static String show(Object v) {
        if (v == null || !v.getClass().isArray()) return String.valueOf(v);
        StringBuilder s = new StringBuilder();
        for (int i = 0; i < Array.getLength(v); i++) {
            if (i > 0) s.append(',');
            s.append(show(Array.get(v, i)));
        }
        return s.toString();
    }
}
